"""Every viewer mode on one suite task, as a reader would open it: each mode recorded with
``egohtr-rl view ... --html``, served by a plain static file server and opened in headless Chromium
(the browser test's helpers, ``tests/viewer/test_browser.py``). Per mode: the recording time, the
G1's pixels on the first picture and the pixels that changed while the timeline played; one
screenshot per mode (viser's software-WebGL notice hidden, as the browser test does; the human clip's
paused at the window's start).

    python benchmarks/viewer_modes.py [--task tasks/suite/climb_seq_1.toml] [--frames 300:500] [--shots DIR]

The modes: the task's motion on its raw mesh, the task, the human clip with its skeleton, and a
zero-action policy's rollout beside the reference (no trained expert needed). Build the task first
(``egohtr-rl suite build --only climb_seq_1``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the browser test's helpers

CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", type=Path, default=REPO / "tasks" / "suite" / "climb_seq_1.toml")
    ap.add_argument("--frames", default="300:500", help="the window of the clip shown (not for the rollout)")
    ap.add_argument("--shots", type=Path, default=None, help="keep one screenshot per mode here")
    args = ap.parse_args()
    if not args.task.is_file():
        sys.exit(f"{args.task}: not built; run `egohtr-rl suite build --only {args.task.stem}`")
    chromium = shutil.which("chromium")
    if chromium is None:
        sys.exit("needs Debian's chromium (apt-get install -y chromium)")

    from playwright.sync_api import sync_playwright

    from egohtr_rl.cli import main as cli
    from egohtr_rl.tasks import load_task
    from tests.viewer.policies import zero_policy_file
    from tests.viewer.test_browser import (
        check_no_notice,
        free_port,
        open_page,
        robot_mask,
        seek_to_start,
        wait_for_pixels,
    )

    task = load_task(args.task)
    work = Path(tempfile.mkdtemp(prefix="viewer-modes-"))
    window = ["--frames", args.frames]
    terrain = ["--terrain", str(task.terrain_mesh)] if task.terrain_mesh else []
    modes = {
        "motion": [str(task.reference), *terrain, *window],
        "task": [str(args.task), *window],
        "rollout": [str(zero_policy_file(args.task, work / "policy.onnx")), "--task", str(args.task)],
    }
    if task.motion_source is not None:
        modes["human"] = [str(task.motion_source), "--skeleton", task.skeleton, *terrain, *window]
    record_s = {}
    for name, argv in modes.items():
        t = time.perf_counter()
        if cli(["view", *argv, "--html", str(work / name)]) != 0:
            sys.exit(f"view {name} failed")
        record_s[name] = time.perf_counter() - t
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "http.server", str(port), "-b", "127.0.0.1", "-d", str(work)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rows = []
    try:
        time.sleep(1.0)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
            for name in modes:
                page = open_page(browser, f"http://127.0.0.1:{port}/{name}/index.html")
                first = wait_for_pixels(page, work / f"{name}.png")
                page.wait_for_timeout(3000)
                check_no_notice(page)
                page.screenshot(path=work / "later.png", timeout=120_000)
                changed = int((first ^ robot_mask(work / "later.png")).sum())
                rows.append((name, record_s[name], int(first.sum()), changed))
                if args.shots:
                    if name == "human":  # playing, software WebGL draws the meshes behind the skeleton's points
                        seek_to_start(page)
                        wait_for_pixels(page, work / f"{name}.png")
                    args.shots.mkdir(parents=True, exist_ok=True)
                    shutil.copy(work / f"{name}.png", args.shots / f"viewer_{args.task.stem}_{name}.png")
                page.close()
            browser.close()
    finally:
        server.terminate()
        shutil.rmtree(work, ignore_errors=True)
    print(f"task {task.name}; machine: {os.cpu_count()}-core CPU, Chromium with software WebGL")
    print("| mode | recording (s) | G1 pixels | pixels changed while playing |")
    print("|---|---|---|---|")
    for name, seconds, pixels, changed in rows:
        print(f"| {name} | {seconds:.1f} | {pixels} | {changed} |")
    return 0 if all(pixels > 300 and changed > 200 for _, _, pixels, changed in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
