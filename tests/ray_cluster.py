"""A real Ray cluster on this machine for tests: a head and worker nodes started with ``ray start`` on
loopback, each with its own resources, ports and auth token; stopped (every process it started) on exit."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Per node: the ports `ray start` would otherwise take from fixed defaults (two nodes on one host collide).
NODE_PORT_FLAGS = (
    "--node-manager-port",
    "--object-manager-port",
    "--dashboard-agent-listen-port",
    "--dashboard-agent-grpc-port",
    "--metrics-export-port",
    "--runtime-env-agent-port",
)
WORKER_PORTS_PER_NODE = 40
OBJECT_STORE_BYTES = 100_000_000  # Ray's minimum is 75 MB; the queue passes no large objects
# Ray's command line, beside this Python (a virtual environment's bin/ need not be on PATH)
RAY = str(Path(sys.executable).with_name("ray")) if Path(sys.executable).with_name("ray").is_file() else "ray"


def free_ports(n: int) -> list[int]:
    socks = []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def free_port_range(n: int) -> int:
    """The first of ``n`` consecutive ports that are free now."""
    for start in range(20000, 60000, n):
        try:
            socks = []
            for p in range(start, start + n):
                s = socket.socket()
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return start
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port range")


class LocalRayCluster:
    """``with LocalRayCluster(head_cpus=0, workers=[1, 1]) as c:`` ... ``c.address``, ``c.env`` (``env``: extra
    variables for the nodes and so for the runs they start)."""

    def __init__(self, head_cpus: float = 0, workers: tuple[float, ...] = (1, 1), env: dict | None = None):
        self.head_cpus, self.workers = head_cpus, workers
        # short: Ray's socket paths under it must stay within the 107 bytes of a unix socket name
        self.temp_dir = Path(tempfile.mkdtemp(prefix="egr-ray-", dir="/tmp"))
        self.env = dict(
            os.environ,
            RAY_AUTH_TOKEN=secrets.token_hex(32),
            RAY_USAGE_STATS_ENABLED="0",
            # Ray starts its workers at nice 15 (its `worker_niceness`) so that its own daemons stay responsive:
            # the runs they start then wait behind the suite's other workers (the cluster tests took 10-15x
            # their time alone on two loaded cores). At 0 they share the cores as every other test does.
            RAY_worker_niceness="0",
            PYTHONUNBUFFERED="1",
        )
        self.env.update(env or {})  # e.g. a test's halt (tests/halt.py), seen by every run the nodes start
        self.address = ""

    def _start(self, args: list[str]) -> None:
        common = ["--node-ip-address", "127.0.0.1", "--num-gpus", "0", "--temp-dir", str(self.temp_dir)]
        common += ["--object-store-memory", str(OBJECT_STORE_BYTES)]
        ports = free_ports(len(NODE_PORT_FLAGS))
        for flag, port in zip(NODE_PORT_FLAGS, ports):
            common += [flag, str(port)]
        first = free_port_range(WORKER_PORTS_PER_NODE)
        common += ["--min-worker-port", str(first), "--max-worker-port", str(first + WORKER_PORTS_PER_NODE - 1)]
        done = subprocess.run([RAY, "start", *args, *common], env=self.env, capture_output=True, text=True, timeout=180)
        if done.returncode != 0:
            raise RuntimeError(f"ray start {' '.join(args)} failed:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")

    def __enter__(self) -> LocalRayCluster:
        try:
            (port,) = free_ports(1)
            self._start(
                ["--head", "--port", str(port), "--num-cpus", str(self.head_cpus), "--include-dashboard", "false"]
                + ["--disable-usage-stats"]
            )
            self.address = f"127.0.0.1:{port}"
            for cpus in self.workers:
                self._start(["--address", self.address, "--num-cpus", str(cpus)])
            self.wait_for_nodes(1 + len(self.workers))
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def wait_for_nodes(self, n: int, timeout_s: float = 60.0) -> None:
        script = "import ray; ray.init(address='%s'); print(sum(x['Alive'] for x in ray.nodes()))" % self.address
        deadline = time.time() + timeout_s
        while True:
            cmd = [sys.executable, "-c", script]
            out = subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=120)
            if out.returncode == 0 and out.stdout.strip().splitlines()[-1:] == [str(n)]:
                return
            if time.time() > deadline:
                raise RuntimeError(f"{n} Ray nodes did not come up: {out.stdout[-500:]} {out.stderr[-1500:]}")
            time.sleep(1)

    def pids(self) -> list[int]:
        """Every process of this cluster: those whose command line names its temp dir, and their workers."""
        mark = str(self.temp_dir).encode()
        found = []
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                cmdline = (entry / "cmdline").read_bytes()
                environ = (entry / "environ").read_bytes()
            except OSError:
                continue
            if mark in cmdline or self.env["RAY_AUTH_TOKEN"].encode() in environ:
                found.append(int(entry.name))
        return [p for p in found if p != os.getpid()]

    def stop(self) -> None:
        for _ in range(3):
            pids = self.pids()
            if not pids:
                break
            for pid in pids:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            time.sleep(0.5)
        shutil.rmtree(self.temp_dir, ignore_errors=True)
