"""Looking at things: ``view`` a motion, a task or a policy in the browser (viser), record it to a
file that plays without a server, or render a motion to MP4."""

from __future__ import annotations

import argparse
import errno
import socket
import time
from pathlib import Path

from egohtr_rl.cli.args import (
    MAX_FPS,
    MAX_PIXELS,
    MIN_PIXELS,
    add_human_options,
    human_load_options,
    number,
    retarget_options,
)
from egohtr_rl.errors import InputError
from egohtr_rl.outputs import check_output_dir, check_output_file


def add_view(sub) -> None:
    p = sub.add_parser(
        "view",
        help=(
            "look at a G1 motion, a task or a policy in the browser (viser); --record/--html save it; --video "
            "renders MP4"
        ),
    )
    p.add_argument(
        "input",
        type=Path,
        help=(
            "a G1 motion (any `convert` format), a task file (.toml), a run directory (with policy.onnx) or a "
            "policy.onnx"
        ),
    )
    p.add_argument(
        "--task", type=Path, default=None, help="the task a policy.onnx plays on (a run directory knows its own)"
    )
    p.add_argument("--terrain", type=Path, default=None, help="a motion's mesh (the one given to retarget)")
    p.add_argument(
        "--skeleton",
        nargs="?",
        const="auto",
        default=None,
        metavar="MAP",
        help=(
            "the input is a human motion: retarget it (nothing written) and show the scaled human beside the G1; "
            "MAP as for retarget (default: detected)"
        ),
    )
    add_human_options(p)
    p.add_argument("--host", default="127.0.0.1", help="address the viewer listens on (0.0.0.0: every interface)")
    p.add_argument("--port", type=number(1, 65535, integer=True), default=8080, help="the viewer's port")
    p.add_argument(
        "--record", type=Path, default=None, metavar="OUT.viser", help="write viser's scene recording, no server"
    )
    p.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="OUT_DIR",
        help="write a folder that plays the recording in a browser from plain files (index.html), no server",
    )
    p.add_argument(
        "--frames",
        type=frame_range,
        default=(0, None),
        metavar="START:END",
        help="show these frames only (END exclusive)",
    )
    p.add_argument(
        "--video", type=Path, default=None, help="render a motion to this .mp4 instead (needs EGL or OSMesa)"
    )
    p.add_argument("--width", type=number(MIN_PIXELS, MAX_PIXELS, integer=True, unit="pixels"), default=480)
    p.add_argument("--height", type=number(MIN_PIXELS, MAX_PIXELS, integer=True, unit="pixels"), default=360)
    p.add_argument(
        "--video-fps", type=number(0, MAX_FPS, lo_open=True, unit="Hz"), default=25.0, help="at most the motion's"
    )
    p.set_defaults(func=cmd_view)


HUMAN_SUFFIXES = (".bvh", ".npy")  # human-only formats (an .npz may be either)


def frame_range(text: str) -> tuple[int, int | None]:
    """``START:END`` (either may be empty) as (start, end or None)."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        start = int(parts[0]) if parts[0] else 0
        end = int(parts[1]) if parts[1] else None
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:END frame numbers, got '{text}'") from None
    if start < 0 or (end is not None and end <= start):
        raise argparse.ArgumentTypeError(f"expected 0 <= START < END, got '{text}'")
    return start, end


def check_port_free(host: str, port: int) -> None:
    """An ``InputError`` naming the port if something already listens there."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError as err:
            why = "is in use" if err.errno == errno.EADDRINUSE else f"cannot be opened ({err.strerror})"
            raise InputError(None, "--port", f"port {port} on {host} {why}; pick another with --port") from None


def cmd_view(args) -> int:
    if args.video is not None:
        return _video(args)
    if args.record is not None:
        if args.record.suffix.lower() != ".viser":
            raise InputError(args.record, "--record", "expected a .viser path")
        check_output_file(args.record, "--record")
    if args.html is not None:
        check_output_dir(args.html, "--html")
    if args.record is None and args.html is None:
        check_port_free(args.host, args.port)
    content = _content(args)
    if args.frames != (0, None):
        # lazy: the viewer's own module, with the input read
        from egohtr_rl.viewer.content import frame_window

        content = frame_window(content, *args.frames)
    # lazy: viser and its web stack only once the input is read
    from tqdm import tqdm

    from egohtr_rl.viewer.server import record, start_server, stop_quietly, write_html, write_recording

    if args.record is not None or args.html is not None:
        with tqdm(total=content.num_frames, desc="recording", unit="frame", disable=None) as bar:
            data = record(content, progress=lambda _: bar.update(1))
        if args.record is not None:
            print(f"wrote {write_recording(data, args.record)} ({len(data) / 1e6:.1f} MB, {content.num_frames} frames)")
        if args.html is not None:
            paths = write_html(data, args.html)
            print(f"wrote {', '.join(str(p) for p in paths)}: open {paths[0]} in a browser, or serve {args.html}")
        return 0
    server, timeline = start_server(content, args.host, args.port)
    print(f"viewer of {content.title} at http://{args.host}:{args.port} (Ctrl-C stops it)")
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        timeline.stop()
        stop_quietly(server)
    return 0


def _content(args):
    """The ``ViewContent`` of the input, by kind."""
    # lazy: each input kind's stack only when it is asked for
    from egohtr_rl.viewer import content

    path = args.input
    if not path.exists():
        raise InputError(path, None, "not found")
    if path.is_dir():
        policy, task, rewards = content.policy_of_run(path)
        return content.from_policy(policy, args.task or task, rewards)
    if path.suffix.lower() == ".onnx":
        # lazy: the export stack only for this input kind
        from egohtr_rl.export.sim2sim import task_of_policy

        return content.from_policy(path, args.task or task_of_policy(path))
    if args.skeleton is not None:
        return content.from_human(path, args.skeleton, human_load_options(args), retarget_options(args), args.terrain)
    if path.suffix.lower() == ".toml":
        return content.from_task(path)
    if path.suffix.lower() in HUMAN_SUFFIXES:
        raise InputError(path, None, "a human motion: add --skeleton to retarget it and see it beside the G1")
    return content.from_motion_file(path, args.terrain)


def _video(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.g1motion.robot_io import read_npz
    from egohtr_rl.render import check_renderer, render_video
    from egohtr_rl.scene.mesh import load_mesh

    if args.video.suffix.lower() != ".mp4":
        raise InputError(args.video, "--video", "expected a .mp4 path")
    check_output_file(args.video, "--video")
    motion = read_npz(args.input, "view")
    check_renderer()
    mesh = None if args.terrain is None else load_mesh(args.terrain, transform=motion.terrain_transform_w)
    path = render_video(motion, args.video, mesh, width=args.width, height=args.height, video_fps=args.video_fps)
    print(f"wrote {path}")
    return 0
