"""The viewer in a real browser (headless Chromium, software WebGL): the live server draws the G1
where the camera puts its pelvis and a frame-slider move in the page changes the picture; the
recorded folder plays from a plain static file server, its timeline running. viser's client tells
a software-WebGL browser so in a notice over the scene; every page hides it, and every screenshot
is taken with no notice on the page.

Screenshots go to ``$EGOHTR_RL_SCREENSHOTS`` when it is set (the README's pictures come from here)."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import DEMO, REPO

pytestmark = pytest.mark.slow(suite_s=100)  # each of its tests
VIEWPORT = (960, 600)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serving(port: int, server: subprocess.Popen, timeout_s: float = 60.0) -> bool:
    """Whether ``server`` accepts connections on ``port`` within ``timeout_s`` (False once it has exited)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline and server.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return True
        except OSError:
            time.sleep(0.1)
    return False


@pytest.fixture(scope="module")
def chromium() -> str:
    """Debian's chromium, installed here if missing (as .ci/run does)."""
    path = shutil.which("chromium")
    if path is None:
        done = subprocess.run(
            "apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium",
            shell=True,
            capture_output=True,
            text=True,
        )
        path = shutil.which("chromium")
        assert path is not None, f"could not install Debian's chromium: {done.stderr[-1000:]}"
    return path


@pytest.fixture(scope="module")
def browser(chromium):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(
            executable_path=chromium, args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
        )
        yield b
        b.close()


# viser's client (``BrowserWarning.tsx``, viser 1.1.1) shows this Mantine notification, which never closes by
# itself, over the scene when the WebGL renderer is a software one (SwiftShader here)
SOFTWARE_WEBGL_NOTICE = "Software WebGL rendering detected"
SOFTWARE_WEBGL_NOTICE_ID = "webgl-software-rendering"
# A style sheet that hides it, put in the page before the client's scripts run: no click needed, so a page
# whose main thread is busy decoding a recording (seconds on two loaded cores) cannot keep it on screen.
HIDE_NOTICE = f"""
new MutationObserver((_, observer) => {{
  if (!document.head) return;
  const style = document.createElement("style");
  style.textContent = "#{SOFTWARE_WEBGL_NOTICE_ID} {{ display: none !important; }}";
  document.head.appendChild(style);
  observer.disconnect();
}}).observe(document, {{ childList: true, subtree: true }});
"""


def open_page(browser, url: str):
    """A page of ``url`` with viser's software-WebGL notice hidden. Headless Chromium draws with
    SwiftShader, so the notice always comes: waiting for it checks that the hidden element is that
    notice (a client that renamed it would leave it on screen, which ``check_no_notice`` refuses)."""
    page = browser.new_page(viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
    page.add_init_script(script=HIDE_NOTICE)
    page.goto(url)
    page.locator(f"#{SOFTWARE_WEBGL_NOTICE_ID}").wait_for(state="attached", timeout=120_000)
    check_no_notice(page)
    return page


def check_no_notice(page) -> None:
    """Nothing covers the scene: the software-WebGL notice is not shown, nor is any other notification."""
    assert not page.get_by_text(SOFTWARE_WEBGL_NOTICE).is_visible(), "the software-WebGL notice is on the page"
    shown = page.locator(".mantine-Notification-root:visible")
    assert shown.count() == 0, f"a notification covers the scene: {shown.all_inner_texts()}"


def seek_to_start(page) -> None:
    """Type 0 into the player's time field: viser's player jumps to the recording's start and pauses
    (``FilePlayback.tsx``); then give software WebGL a few seconds to draw that frame.

    Typed twice: while the recording plays, the player rewrites the field 120 times a second, and a
    rewrite between Playwright's select-all and its typing can leave the 0 after the shown time (a
    suite run on 2026-12-22 stayed paused at 1.0 s: most likely "1.0" became "1.00"). Any typed time
    pauses the player, so the second 0 goes into a field nothing rewrites."""
    time_field = page.locator("input.mantine-NumberInput-input").first
    for _ in range(2):
        time_field.fill("0", timeout=120_000)
        time_field.blur(timeout=120_000)
    page.wait_for_timeout(5000)  # had it kept playing, the field would read 5 s or more by now
    shown = float(time_field.input_value())
    page.wait_for_timeout(2000)
    again = float(time_field.input_value())
    # on loaded cores the player may run a few frames before the seek pauses it: paused near the start
    assert shown < 1.0 and again == shown, f"the player did not stay at the start: it shows {shown} s, then {again} s"


def keep(png: Path, name: str) -> None:
    out = os.environ.get("EGOHTR_RL_SCREENSHOTS")
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        shutil.copy(png, Path(out) / name)


def robot_mask(png: Path) -> np.ndarray:
    """Pixels of the G1's steel-blue parts (the viewer's robot palette, ``viewer.geometry``, as the
    browser shades it, e.g. (136, 162, 209)): a moderate blue excess over red and green, which the
    page's saturated blues (buttons, slider, axes: blue - red ~ 200) and greys do not have."""
    import imageio.v2 as imageio

    rgb = imageio.imread(png)[..., :3].astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (b - r > 30) & (b - r < 120) & (g - r > 8) & (g - r < 50) & (b - g > 20)


def project(point, position, look_at, fov_rad, size) -> np.ndarray:
    """Pixel (x, y) of a world point for a pinhole camera with +z up and vertical field of view ``fov_rad``."""
    fwd = np.asarray(look_at, float) - position
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    d = np.asarray(point, float) - position
    f = (size[1] / 2) / np.tan(fov_rad / 2)
    return np.array([size[0] / 2 + f * d @ right / (d @ fwd), size[1] / 2 - f * d @ up / (d @ fwd)])


ROBOT_PIXELS = 300  # more G1-coloured pixels than this: the G1 is on the canvas


def wait_for_pixels(page, path: Path, timeout_s: float = 240.0) -> np.ndarray:
    """Screenshots until the G1 shows (more than ``ROBOT_PIXELS``, as the checks after it require):
    software WebGL on two cores takes tens of seconds to draw the first frames in full colour (the
    scene fades in while the recording loads). Each with no notice over the scene."""
    deadline = time.time() + timeout_s
    while True:
        check_no_notice(page)
        page.screenshot(path=path, timeout=120_000)
        mask = robot_mask(path)
        if mask.sum() > ROBOT_PIXELS or time.time() > deadline:
            return mask
        page.wait_for_timeout(2000)


def other_pose_shows(page, mask: np.ndarray, path: Path, tries: int = 6) -> bool:
    """Whether a screenshot within ``tries`` steps of 1.3 s shows the G1 other than in ``mask``. Not one
    picture after a fixed wait: a suite run on 2026-12-22 took two identical pictures of the task page
    3 s apart. Its 2 s recording loops, so a wait and a screenshot that take a multiple of 2 s find the
    same pose, and software WebGL on two loaded cores can go seconds without drawing a frame."""
    for _ in range(tries):
        page.wait_for_timeout(1300)
        check_no_notice(page)
        page.screenshot(path=path, timeout=120_000)
        if (mask ^ robot_mask(path)).sum() > 200:
            return True
    return False


def check_pelvis_pixel(mask: np.ndarray, pelvis_w, position, look_at, fov) -> np.ndarray:
    """The pelvis projects inside the G1's silhouette (2nd-98th percentiles: a few anti-aliased edges
    of the page's blues pass the colour test), near its horizontal middle; returns that pixel."""
    assert mask.sum() > ROBOT_PIXELS, "the G1 is not on the canvas"
    ys, xs = np.nonzero(mask)
    want = project(pelvis_w, position, look_at, fov, VIEWPORT)
    (x_lo, x_hi), (y_lo, y_hi) = np.percentile(xs, [2, 98]), np.percentile(ys, [2, 98])
    assert x_lo - 10 <= want[0] <= x_hi + 10 and y_lo - 10 <= want[1] <= y_hi + 10, (want, x_lo, x_hi, y_lo, y_hi)
    assert abs(np.median(xs) - want[0]) < 45
    return want


def test_live_viewer_draws_the_g1_at_its_pelvis_and_follows_the_slider(browser, tmp_path):
    from egohtr_rl.viewer.content import from_motion_file
    from egohtr_rl.viewer.server import start_server, stop_quietly

    content = from_motion_file(DEMO / "flat_cmu_01_01_g1.npz")
    port = free_port()
    server, timeline = start_server(content, "127.0.0.1", port)
    try:
        timeline.follow.value = False  # a fixed camera, so the pelvis has one expected pixel
        pelvis = timeline.viewer.robot.pelvis_w[0]
        position = pelvis + np.array([0.3, -3.2, 0.6])
        look_at = pelvis + np.array([0.45, 0.0, 0.0])  # the pelvis sits left of the image centre
        query = (
            f"initialCameraPosition={','.join(map(str, position))}&initialCameraLookAt={','.join(map(str, look_at))}"
        )
        page = open_page(browser, f"http://127.0.0.1:{port}/?{query}")
        deadline = time.time() + 60
        while not server.get_clients() and time.time() < deadline:
            time.sleep(0.5)
        client = next(iter(server.get_clients().values()))
        first = wait_for_pixels(page, tmp_path / "first.png")
        keep(tmp_path / "first.png", "viewer_motion.png")
        camera = (np.asarray(client.camera.position), np.asarray(client.camera.look_at), float(client.camera.fov))
        want = check_pelvis_pixel(first, pelvis, *camera)
        assert want[0] < VIEWPORT[0] / 2 - 40  # the check is not the trivial image centre
        # move the frame slider in the page: the server follows and the G1 stands where frame 500 puts it
        slider = page.get_by_role("slider").first
        slider.focus()
        slider.press("End")
        deadline = time.time() + 60
        while timeline.frame.value != content.num_frames - 1 and time.time() < deadline:
            time.sleep(0.5)
        assert timeline.frame.value == content.num_frames - 1
        page.wait_for_timeout(3000)
        check_no_notice(page)
        page.screenshot(path=tmp_path / "last.png", timeout=120_000)
        last = robot_mask(tmp_path / "last.png")
        moved = check_pelvis_pixel(last, timeline.viewer.robot.pelvis_w[-1], *camera)
        assert np.linalg.norm(moved - want) > 15 and (first ^ last).sum() > 500  # another pose, another picture
    finally:
        timeline.stop()
        stop_quietly(server)


def test_recorded_folders_play_from_a_static_server(browser, tmp_path, zero_policy):
    """A task (2 s of the climb, scan points and start frames), a policy rollout beside its reference
    and a human clip retargeted beside its scaled skeleton."""
    from egohtr_rl.cli import main

    site = tmp_path / "site"
    task = str(REPO / "tasks" / "climb_box_up.toml")
    assert main(["view", task, "--html", str(site / "task"), "--frames", "200:300"]) == 0
    flat_task = str(REPO / "tasks" / "flat_cmu_01_01.toml")
    assert main(["view", str(zero_policy), "--task", flat_task, "--html", str(site / "rollout")]) == 0
    clip = tmp_path / "human.npy"  # 1 s of the human climb, retargeted in the viewer with its skeleton
    np.save(clip, np.load(DEMO / "climb_box_up_human.npy")[300:420])
    boxes = str(DEMO / "climb_boxes.obj")
    assert main(["view", str(clip), "--skeleton", "--terrain", boxes, "--html", str(site / "human")]) == 0
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "http.server", str(port), "-b", "127.0.0.1", "-d", str(site)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        assert serving(port, server), "the static server did not start"
        # the bare client that fetches recording.viser is served as it is (one page load per folder
        # keeps the test inside CI's time; both pages are viser's same player)
        import urllib.request

        client = urllib.request.urlopen(f"http://127.0.0.1:{port}/task/client.html", timeout=30).read().decode()
        recording = urllib.request.urlopen(f"http://127.0.0.1:{port}/task/recording.viser", timeout=30).read()
        assert (
            'window.__VISER_EMBED_DATA__="' not in client
            and recording == (site / "task" / "recording.viser").read_bytes()
        )
        pages = (  # (page, its picture while playing, its picture paused at the clip's start)
            ("task/index.html", "viewer_task.png", None),
            ("rollout/index.html", "viewer_rollout.png", None),
            # playing, software WebGL draws the G1's meshes a few frames behind the skeleton's points:
            # the README's picture of this mode is of one frame, paused
            ("human/index.html", None, "viewer_skeleton.png"),
        )
        for page_name, shot, paused_shot in pages:
            page = open_page(browser, f"http://127.0.0.1:{port}/{page_name}")
            mask = wait_for_pixels(page, tmp_path / "a.png")
            assert mask.sum() > ROBOT_PIXELS, f"{page_name}: the G1 is not on the canvas"
            if shot:
                keep(tmp_path / "a.png", shot)
            # the recording plays: a picture a little later shows the G1 in another pose
            assert other_pose_shows(page, mask, tmp_path / "b.png"), f"{page_name}: the timeline does not play"
            if paused_shot:
                seek_to_start(page)
                start = wait_for_pixels(page, tmp_path / "c.png")
                assert start.sum() > ROBOT_PIXELS, f"{page_name}: no G1 at the start"
                keep(tmp_path / "c.png", paused_shot)
            page.close()
    finally:
        server.terminate()
