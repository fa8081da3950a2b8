"""The queue on an existing Ray cluster: resources per run, storage that every node sees, retries.

- **Placement.** Each run is one Ray task asking for ``gpus_per_run`` GPUs (default 1 when the cluster
  has GPUs, else 0; a fraction packs runs onto a GPU, and the run's JAX memory fraction follows the
  share) and ``cpus_per_run`` CPUs. A run that no node could ever hold is refused before anything is
  submitted or written, with the cluster's nodes in the message.
- **Storage.** Ray has no shared disk, and the runs write their directories where they train: ``--out``
  (and the task files and their inputs) must be on a path that every node mounts at the same place
  (NFS, a cluster file system, or one machine's disk for a one-machine cluster). ``check_shared``
  proves it before submitting: the driver writes a sentinel file in ``--out`` that a task pinned to
  each node reads back and answers beside. The result store (``--store``) is written by the driver alone.
- **Faults.** A task whose worker dies (its process or its node's raylet killed, the node lost) or
  whose run is killed by a signal is retried up to ``max_retries`` times, anywhere; the retry resumes
  from the run's latest checkpoint in the shared directory. A run that fails on its own input (exit 2)
  or crashes is not retried; its error line is reported with the other failures. Ctrl-C on the
  driver cancels the cluster's tasks; rows of finished runs are already in the store.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import socket
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from egohtr_rl.errors import InputError
from egohtr_rl.runner.process import child_env, exit_reason, start_run
from egohtr_rl.runner.spec import RunSpec
from egohtr_rl.tasks import load_task

# How long the nodes may take to answer the storage check (a worker process starts on each).
PROBE_TIMEOUT_S = 180.0
# How often a waiting queue looks for nodes that left, or for none that can hold a run.
WATCH_EVERY_S = 30.0
SENTINEL_PREFIX = ".egohtr-rl-shared-"
CONNECT_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class RayOptions:
    """What ``--ray-address``, ``--gpus-per-run``, ``--cpus-per-run`` and ``--max-retries`` ask for."""

    address: str
    gpus_per_run: float | None = None  # None: 1 if the cluster has GPUs, else 0
    cpus_per_run: float = 1.0
    max_retries: int = 3  # retries of a run whose worker or node died


def node_label(host: str, node_id: str) -> str:
    """``host/first 8 hex digits of the node id`` (several nodes may share a host): the name a
    results row records and the queue prints."""
    return f"{host}/{node_id[:8]}"


@dataclass(frozen=True)
class Node:
    node_id: str
    host: str
    ip: str
    cpus: float
    gpus: float
    memory_gb: float

    @property
    def name(self) -> str:
        return node_label(self.host, self.node_id)

    def holds(self, cpus: float, gpus: float) -> bool:
        return self.cpus >= cpus and self.gpus >= gpus

    def describe(self) -> str:
        return f"{self.name} ({self.ip}): {self.cpus:g} CPU, {self.gpus:g} GPU, {self.memory_gb:.1f} GB"


@dataclass(frozen=True)
class Cluster:
    """A connected cluster and the resources each run asks for."""

    address: str
    nodes: tuple[Node, ...]
    gpus_per_run: float
    cpus_per_run: float
    max_retries: int

    def run_nodes(self) -> tuple[Node, ...]:
        """The nodes that can hold a run."""
        return tuple(n for n in self.nodes if n.holds(self.cpus_per_run, self.gpus_per_run))

    def describe(self) -> str:
        gpu = f"{self.gpus_per_run:g} GPU" if self.gpus_per_run else "0 GPU (JAX on CPU)"
        each = f"each run asks for {self.cpus_per_run:g} CPU, {gpu}"
        lines = [f"Ray cluster at {self.address}: {len(self.nodes)} nodes; {each}"]
        lines += [f"  {n.describe()}" for n in self.nodes]
        return "\n".join(lines)


def _import_ray():
    try:  # lazy: Ray is an optional extra
        import ray
    except ImportError:
        raise InputError(None, "--ray-address", "Ray is not installed: pip install 'egohtr-rl[ray]'") from None
    return ray


def alive_nodes(ray) -> tuple[Node, ...]:
    nodes = []
    for n in ray.nodes():
        if not n.get("Alive"):
            continue
        res = n.get("Resources", {})
        nodes.append(
            Node(
                node_id=n["NodeID"],
                host=n.get("NodeManagerHostname", "?"),
                ip=n.get("NodeManagerAddress", "?"),
                cpus=float(res.get("CPU", 0.0)),
                gpus=float(res.get("GPU", 0.0)),
                memory_gb=float(res.get("memory", 0.0)) / 1e9,
            )
        )
    return tuple(sorted(nodes, key=lambda n: (n.ip, n.node_id)))


def check_fits(nodes: tuple[Node, ...], address: str, cpus: float, gpus: float) -> None:
    """Refuse runs that no node could ever hold (Ray would keep them pending forever)."""
    if any(n.holds(cpus, gpus) for n in nodes):
        return
    field = "--cpus-per-run" if any(n.gpus >= gpus for n in nodes) else "--gpus-per-run"
    have = "; ".join(f"{n.name} {n.cpus:g} CPU {n.gpus:g} GPU" for n in nodes) or "no live node"
    need = f"{gpus:g} GPU and {cpus:g} CPU"
    problem = f"no node of the Ray cluster at {address} can hold a run asking for {need} (nodes: {have})"
    raise InputError(None, field, problem)


def _check_reachable(address: str) -> None:
    """A ``HOST:PORT`` address must accept a connection (Ray itself would retry for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", "ray://...": Ray's own resolution
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        problem = f"no Ray cluster at {address!r}: {err.strerror or err} (is `ray start --head` running there?)"
        raise InputError(None, "--ray-address", problem) from None


def connect(options: RayOptions) -> Cluster:
    """Join the cluster at ``options.address`` and check that its nodes can hold a run; nothing is
    submitted or written. Raises ``InputError`` (no cluster there, no node big enough)."""
    ray = _import_ray()
    _check_reachable(options.address)
    try:
        ray.init(address=options.address, logging_level=logging.WARNING, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise InputError(None, "--ray-address", f"no Ray cluster at {options.address!r}: {err}") from None
    nodes = alive_nodes(ray)
    gpus = options.gpus_per_run
    if gpus is None:
        gpus = 1.0 if any(n.gpus > 0 for n in nodes) else 0.0
    try:
        check_fits(nodes, options.address, options.cpus_per_run, gpus)
    except InputError:
        ray.shutdown()
        raise
    return Cluster(options.address, nodes, gpus, options.cpus_per_run, options.max_retries)


def _probe(sentinel: str, token: str, inputs: list[str]) -> tuple[str, bool, list[str]]:
    """On one node: does it see the driver's sentinel (it answers beside it) and the runs' inputs?"""
    import ray  # lazy: runs on a node, inside a Ray worker

    node_id = ray.get_runtime_context().get_node_id()
    path = Path(sentinel)
    try:
        seen = path.read_text() == token
    except OSError:
        seen = False
    if seen:
        try:
            Path(f"{sentinel}.{node_id}").write_text(token)
        except OSError:
            seen = False
    return node_id, seen, [p for p in inputs if not os.access(p, os.R_OK)]


def check_shared(cluster: Cluster, out_dir: Path, inputs: list[Path]) -> None:
    """Every node that can hold a run sees ``out_dir`` (reads the driver's file, writes one the driver
    reads) and can read each of ``inputs``; else ``InputError`` naming the node and the path."""
    ray = _import_ray()
    # lazy: Ray is an optional extra
    from ray.exceptions import GetTimeoutError
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    token = uuid.uuid4().hex
    sentinel = out_dir / f"{SENTINEL_PREFIX}{token}"
    sentinel.write_text(token)
    nodes = {n.node_id: n for n in cluster.run_nodes()}
    probe = ray.remote(_probe)
    try:
        refs = [
            probe.options(num_cpus=0, scheduling_strategy=NodeAffinitySchedulingStrategy(node_id, soft=False)).remote(
                str(sentinel), token, [str(p) for p in inputs]
            )
            for node_id in nodes
        ]
        try:
            answers = ray.get(refs, timeout=PROBE_TIMEOUT_S)
        except GetTimeoutError:
            raise InputError(
                None, "--ray-address", f"the nodes did not all answer the storage check within {PROBE_TIMEOUT_S:.0f} s"
            ) from None
        for node_id, seen, missing in answers:
            node = nodes[node_id]
            reply = Path(f"{sentinel}.{node_id}")
            if not seen or not (reply.is_file() and reply.read_text() == token):
                raise InputError(
                    out_dir,
                    None,
                    f"not the same directory on node {node.name} ({node.ip}): Ray has no shared disk, so --out must "
                    "be on a path that every node mounts at the same place (NFS or a cluster file system)",
                )
            if missing:
                raise InputError(
                    missing[0],
                    None,
                    f"not readable on node {node.name} ({node.ip}): every node needs the task "
                    "files and their inputs at the same path",
                )
    finally:
        for path in out_dir.glob(f"{SENTINEL_PREFIX}{token}*"):
            path.unlink(missing_ok=True)


class RunInterrupted(RuntimeError):
    """A run's process was killed by a signal (out of memory, a node going down): Ray retries it."""


class RunError(RuntimeError):
    """A run failed on its own (exit 2 on its input, or a crash): not retried."""


def _train_task(run_dir: str, spec: dict, gpus_per_run: float) -> str:
    """A Ray task: one run as a child process on this node; returns the node's name."""
    import ray  # lazy: runs on a node, inside a Ray worker

    node = node_label(socket.gethostname(), ray.get_runtime_context().get_node_id())
    device = ",".join(str(i) for i in ray.get_gpu_ids()) if gpus_per_run > 0 else "none"
    env = child_env(dict(os.environ), device, min(gpus_per_run, 1.0), node)
    where = f"node {node} (Ray worker pid {os.getpid()}, CUDA_VISIBLE_DEVICES={env['CUDA_VISIBLE_DEVICES']})"
    path = Path(run_dir)
    proc = start_run(path, RunSpec(**spec), env, where)
    code = proc.wait()
    if code == 0:
        return node
    reason = f"on node {node}: {exit_reason(path, code)}"
    raise RunInterrupted(reason) if code < 0 else RunError(reason)


def _inputs(runs: list[RunSpec]) -> list[Path]:
    """The files the runs read: task files, their clips and meshes, substitute clips."""
    paths: set[Path] = set()
    for r in runs:
        task = load_task(r.task)
        paths |= {Path(r.task), task.reference}
        paths |= {p for p in (task.terrain_mesh, r.reference and Path(r.reference)) if p is not None}
    return sorted(paths)


def run_cluster(
    runs: list[RunSpec],
    out_dir: Path,
    cluster: Cluster,
    on_finish: Callable[[RunSpec, Path], None] | None = None,
) -> list[str]:
    """One Ray task per run of ``runs`` (the unfinished ones), ``on_finish`` as each ends; returns
    the failures, one line each."""
    ray = _import_ray()
    out_dir = out_dir.resolve()  # the nodes' working directories are not the driver's
    runs = [dataclasses.replace(r, reference=r.reference and str(Path(r.reference).resolve())) for r in runs]
    print(cluster.describe())
    check_shared(cluster, out_dir, _inputs(runs))
    remote = ray.remote(_train_task).options(
        num_cpus=cluster.cpus_per_run,
        num_gpus=cluster.gpus_per_run,
        max_retries=cluster.max_retries,
        retry_exceptions=[RunInterrupted],
    )
    pending = {remote.remote(str(out_dir / r.name), dataclasses.asdict(r), cluster.gpus_per_run): r for r in runs}
    failures: list[str] = []
    bar = tqdm(total=len(runs), desc="runs", unit="run", disable=None)
    last_watch = time.monotonic()
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=5.0)
            if not done:
                if time.monotonic() - last_watch > WATCH_EVERY_S:
                    last_watch = time.monotonic()
                    _warn_if_stuck(ray, cluster)
                continue
            spec = pending.pop(done[0])
            bar.update(1)
            try:
                node = ray.get(done[0])
            except Exception as err:  # a run's failure is reported with the others, the queue goes on
                failures.append(f"{spec.name} ({_cause(err)})")
                continue
            bar.write(f"{spec.name}: finished on node {node}")
            if on_finish is not None:
                on_finish(spec, out_dir / spec.name)
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        print(f"cancelled {len(pending)} runs on the cluster; finished runs are kept", file=sys.stderr)
        raise
    finally:
        bar.close()
        ray.shutdown()
    return failures


def _cause(err: Exception) -> str:
    """The one line of a Ray task failure: our own error's message, else Ray's first line."""
    cause = getattr(err, "cause", None)
    if isinstance(cause, (RunInterrupted, RunError)):
        return str(cause)
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}"


def _warn_if_stuck(ray, cluster: Cluster) -> None:
    nodes = alive_nodes(ray)
    if not any(n.holds(cluster.cpus_per_run, cluster.gpus_per_run) for n in nodes):
        have = "; ".join(n.describe() for n in nodes) or "none"
        print(
            f"waiting: no live node can hold a run asking for {cluster.gpus_per_run:g} GPU and "
            f"{cluster.cpus_per_run:g} CPU (live nodes: {have})",
            file=sys.stderr,
        )
