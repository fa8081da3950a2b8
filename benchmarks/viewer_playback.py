"""Does a long clip play at real time in the browser? The live viewer (``egohtr-rl view``) of a clip
of about 25 s (1250 frames at 50 fps) with headless Chromium connected, "play" ticked at speed 1:

- frames the server advanced per second of wall-clock, against the clip's rate (real-time factor);
- what one frame's update costs the server (pose every G1 part, status text, camera follow);
- scene messages the page received per second over its websocket, and the frames it drew
  (``requestAnimationFrame`` callbacks per second; software WebGL here, a GPU's on a desktop).

    python benchmarks/viewer_playback.py [--clip NPZ] [--seconds 20] [--json OUT]

The default clip is the suite's longest climb (``tasks/suite/climb_seq_2.toml``'s reference, 25.1 s;
``egohtr-rl suite build`` makes it). Prints the figures and the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import socket
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TASK = REPO / "tasks" / "suite" / "climb_seq_2.toml"
# counts the page's animation frames in window.__frames
COUNT_DRAWS = "window.__frames = 0; (function tick() { window.__frames++; requestAnimationFrame(tick); })()"
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{os.cpu_count()}-core CPU ({cpu}), no GPU: Chromium's WebGL in software (SwiftShader)"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clip", type=Path, default=None, help="G1 motion npz (default: climb_seq_2's reference)")
    ap.add_argument("--seconds", type=float, default=20.0, help="wall-clock of playback measured")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    from playwright.sync_api import sync_playwright

    from egohtr_rl.tasks import load_task
    from egohtr_rl.viewer.content import from_motion_file
    from egohtr_rl.viewer.server import start_server, stop_quietly

    clip, terrain = args.clip, None
    if clip is None:
        if not DEFAULT_TASK.is_file():
            sys.exit(f"{DEFAULT_TASK}: not built; run `egohtr-rl suite build --only climb_seq_2` or pass --clip")
        task = load_task(DEFAULT_TASK)
        clip, terrain = task.reference, task.terrain_mesh
    content = from_motion_file(clip, terrain)
    n, fps = content.num_frames, content.fps
    print(f"clip {clip.name}: {n} frames at {fps:g} fps ({(n - 1) / fps:.1f} s), {content.model.ngeom} G1 geoms")

    chromium = shutil.which("chromium")
    if chromium is None:
        sys.exit("needs Debian's chromium (apt-get install -y chromium)")
    port = free_port()
    server, timeline = start_server(content, "127.0.0.1", port)
    messages: list[tuple[float, int]] = []
    try:
        # the server's own cost of one frame (the play loop's body), with no client slowing it
        t = time.perf_counter()
        for frame in range(0, min(n, 200)):
            timeline.frame.value = frame
        update_ms = 1e3 * (time.perf_counter() - t) / min(n, 200)
        timeline.frame.value = 0
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 960, "height": 600})
            page.on(
                "websocket",
                lambda ws: ws.on("framereceived", lambda payload: messages.append((time.perf_counter(), len(payload)))),
            )
            page.goto(f"http://127.0.0.1:{port}/")
            deadline = time.time() + 120
            while not server.get_clients() and time.time() < deadline:
                time.sleep(0.5)
            page.wait_for_timeout(15_000)  # the first frames: meshes uploaded, shaders compiled
            page.evaluate(COUNT_DRAWS)
            start_frame, n_messages = int(timeline.frame.value), len(messages)
            t0 = time.perf_counter()
            timeline.playing.value = True
            page.wait_for_timeout(int(1e3 * args.seconds))
            timeline.playing.value = False
            elapsed = time.perf_counter() - t0
            drawn = page.evaluate("window.__frames")
            shown = (int(timeline.frame.value) - start_frame) % n
            got = messages[n_messages:]
            browser.close()
    finally:
        timeline.stop()
        stop_quietly(server)
    result = {
        "clip": clip.name,
        "frames": n,
        "fps": fps,
        "seconds": round(elapsed, 2),
        "server_update_ms": round(update_ms, 2),
        "frames_advanced_per_s": round(shown / elapsed, 1),
        "real_time_factor": round(shown / elapsed / fps, 3),
        "ws_messages_per_s": round(len(got) / elapsed, 1),
        "ws_kib_per_s": round(sum(b for _, b in got) / 1024 / elapsed, 1),
        "browser_draws_per_s": round(drawn / elapsed, 1),
        "machine": machine(),
    }
    print(f"machine: {result['machine']}")
    print(
        f"server: {result['server_update_ms']} ms per frame update; played {shown} frames in {elapsed:.1f} s = "
        f"{result['frames_advanced_per_s']} frames/s, {result['real_time_factor']:.2f} x real time"
    )
    print(
        f"browser: {result['ws_messages_per_s']} scene messages/s ({result['ws_kib_per_s']} KiB/s), "
        f"{result['browser_draws_per_s']} frames drawn/s"
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
