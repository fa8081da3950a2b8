"""Third-party noise is dropped from the output; anything else those sources print still shows."""

from __future__ import annotations

import os
import select
import subprocess
import sys
from pathlib import Path

from egohtr_rl.quiet import QuietImport

AOT_LINE = (
    "E1216 18:14:55.359242    7317 cpu_aot_loader.cc:220] Loading XLA:CPU AOT result. Target machine feature "
    "+prefer-no-gather is not  supported on the host machine. Machine type used for XLA:CPU compilation doesn't match"
)


def test_absent_warp_lines_dropped_other_import_failures_kept(tmp_path, monkeypatch, capsys):
    (tmp_path / "noisy_warp_mod.py").write_text(
        "print(\"Failed to import warp: No module named 'warp'\")\n"
        "print(\"Failed to import mujoco_warp: No module named 'warp'\")\n"
        "print('Failed to import warp: CUDA driver too old')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    finder = QuietImport("noisy_warp_mod")
    sys.meta_path.insert(0, finder)
    try:
        import noisy_warp_mod  # noqa: F401
    finally:
        sys.meta_path.remove(finder)
        sys.modules.pop("noisy_warp_mod", None)
    assert capsys.readouterr().out.splitlines() == ["Failed to import warp: CUDA driver too old"]


def test_native_stderr_filter_drops_only_the_aot_false_alarm():
    code = (
        "import os; from egohtr_rl.quiet import filter_fd2; filter_fd2()\n"
        f"os.write(2, {(AOT_LINE + chr(10)).encode()!r})\n"
        "os.write(2, b'E0000 cpu_aot_loader.cc:220] Target machine feature +avx512f is not supported\\n')\n"
        "import sys, time; print('real error', file=sys.stderr)\n"
        "os.write(2, b'\\rtrain 50%'); time.sleep(0.5); os.write(2, b'\\rtrain 100%\\n')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert done.returncode == 0
    assert done.stderr.split(b"\n") == [
        b"E0000 cpu_aot_loader.cc:220] Target machine feature +avx512f is not supported",
        b"real error",
        b"\rtrain 50%\rtrain 100%",
        b"",
    ]


def test_progress_bar_updates_are_not_held_back():
    """A partial line that is not the start of an XLA log line is passed on before its newline: the child
    writes one and waits; the test reads it (within 60 s) and only then lets the child exit without flushing."""
    code = (
        "import os, sys; from egohtr_rl.quiet import filter_fd2; filter_fd2()\n"
        "os.write(2, b'\\rtrain 50%'); sys.stdin.readline(); os._exit(0)\n"  # no newline, no atexit flush
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        seen = b""
        while seen != b"\rtrain 50%" and select.select([proc.stderr], [], [], 60)[0]:
            chunk = os.read(proc.stderr.fileno(), 100)
            if not chunk:
                break
            seen += chunk
        assert seen == b"\rtrain 50%"
        proc.communicate(b"go\n", timeout=60)
    finally:
        proc.kill()
        proc.wait()


def test_train_py_runs_the_command_as_a_program_with_the_filter():
    """`python train.py` calls the CLI with an argv list; it still filters the warm-cache XLA lines."""
    pjrt = (
        b"W1217 09:15:20.627063   26401 pjrt_executable.cc:642] Assume version compatibility. "
        b"PjRt-IFRT does not track XLA executable versions.\n"
    )
    code = (
        "import os, sys; from egohtr_rl.cli import main\n"
        "status = main(['convert', 'nothere.csv', '--out', 'x.npz'], program=True)\n"
        f"os.write(2, {pjrt!r}); print('after', status, file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    lines = done.stderr.decode().splitlines()
    assert lines[-1] == "after 2" and "nothere.csv" in lines[-2] and "pjrt_executable" not in done.stderr.decode()
    assert "program=True" in (Path(__file__).parents[1] / "train.py").read_text()
