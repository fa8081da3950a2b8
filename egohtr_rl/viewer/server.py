"""The browser viewer (viser): a ``ViewContent`` drawn once, posed per frame, with a timeline; its
scene recording (``.viser``) and a self-contained folder that plays it from plain files."""

from __future__ import annotations

import base64
import contextlib
import io
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

from egohtr_rl.atomic import atomic_path, atomic_paths
from egohtr_rl.robot import g1
from egohtr_rl.viewer.content import ViewContent
from egohtr_rl.viewer.geometry import PartMesh, body_positions, part_poses, robot_parts

TERRAIN_RGB = (196, 178, 140)
GHOST_RGB = (240, 150, 60)
CONTACT_RGB, NO_CONTACT_RGB = (40, 200, 90), (150, 150, 150)
VALID_RGB, INVALID_RGB = (40, 170, 80), (210, 60, 50)
CAMERA_OFFSET_M = np.array([1.5, -1.9, 0.8])  # from the pelvis: front-right, above
SPEEDS = ("0.25", "0.5", "1", "2", "4")
SOLE_RADIUS_M = 0.07
SKELETON_RGB, TARGET_RGB, ERROR_RGB, BONE_RGB = (120, 120, 120), (250, 200, 40), (220, 40, 40), (230, 170, 30)
# one colour per reward term in the rollout's plot (matplotlib's tab10)
TERM_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)


@dataclass(frozen=True, eq=False)
class Posed:
    """The per-frame poses of a G1 (its visual geoms) and where its pelvis and feet are."""

    parts: list[PartMesh]
    pos_w: np.ndarray  # (T, G, 3)
    wxyz: np.ndarray  # (T, G, 4)
    pelvis_w: np.ndarray  # (T, 3)
    feet_w: np.ndarray  # (T, 2, 3)


def pose_robot(content: ViewContent, qpos: np.ndarray, parts: list[PartMesh]) -> Posed:
    pos, wxyz = part_poses(content.model, qpos, [p.geom_id for p in parts])
    feet = np.stack([body_positions(content.model, qpos, b) for b in g1.FOOT_BODIES], axis=1)
    return Posed(parts, pos, wxyz, body_positions(content.model, qpos, g1.ROOT_BODY), feet)


def _height_colours(z: np.ndarray) -> np.ndarray:
    """Blue (low) to yellow (high) over the points' own range."""
    t = (z - z.min()) / max(float(np.ptp(z)), 1e-6)
    return np.stack([60 + 190 * t, 90 + 130 * t, 220 - 170 * t], axis=-1).astype(np.uint8)


class HumanOverlay:
    """The scaled human a retarget started from: its joints (grey), the IK's targets (yellow) joined
    along the G1's limbs, and a red line from each target to the G1 body it drives."""

    def __init__(self, scene, content: ViewContent):
        self.content = content
        self.bones = np.array(content.target_bones, int).reshape(-1, 2)
        self.joints = scene.add_point_cloud(
            "/human/joints", content.skeleton_w[0], SKELETON_RGB, point_size=0.025, point_shape="circle"
        )
        self.targets = scene.add_point_cloud(
            "/human/targets", content.targets_w[0], TARGET_RGB, point_size=0.045, point_shape="circle"
        )
        self.limbs = scene.add_line_segments("/human/bones", self._limbs(0), BONE_RGB, thickness=0.012)
        self.errors = scene.add_line_segments("/human/errors", self._errors(0), ERROR_RGB, thickness=0.006)

    def _limbs(self, t: int) -> np.ndarray:
        return self.content.targets_w[t][self.bones]  # (B, 2, 3)

    def _errors(self, t: int) -> np.ndarray:
        return np.stack([self.content.targets_w[t], self.content.target_bodies_w[t]], axis=1)  # (N, 2, 3)

    def show(self, t: int) -> None:
        self.joints.points = self.content.skeleton_w[t]
        self.targets.points = self.content.targets_w[t]
        self.limbs.points = self._limbs(t)
        self.errors.points = self._errors(t)


class Viewer:
    """Draws ``content`` into ``server``'s scene; ``show(frame)`` poses everything at one frame."""

    def __init__(self, server: viser.ViserServer, content: ViewContent):
        self.server, self.content = server, content
        parts = robot_parts(content.model)
        self.robot = pose_robot(content, content.qpos, parts)
        self.ghost = None if content.ghost_qpos is None else pose_robot(content, content.ghost_qpos, parts)
        scene = server.scene
        scene.set_up_direction("+z")
        scene.add_grid("/ground", 20.0, 20.0, cell_size=0.5, section_size=1.0, position=self._ground_centre())
        for i, mesh in enumerate(content.terrain):
            scene.add_mesh_simple(
                f"/terrain/piece_{i}", mesh.vertices, mesh.faces, color=TERRAIN_RGB, flat_shading=True, side="double"
            )
        if content.crop_box_w is not None:
            lo, hi = content.crop_box_w
            scene.add_box(
                "/crop_box",
                color=(90, 90, 200),
                dimensions=tuple(hi - lo),
                position=tuple((lo + hi) / 2),
                wireframe=True,
            )
        self.parts = [
            scene.add_mesh_simple(f"/g1/part_{p.geom_id}", p.vertices, p.faces, color=p.rgb) for p in self.robot.parts
        ]
        self.ghost_parts = []
        if self.ghost is not None:
            self.ghost_parts = [
                scene.add_mesh_simple(
                    f"/reference/part_{p.geom_id}",
                    p.vertices,
                    p.faces,
                    color=GHOST_RGB,
                    opacity=0.35,
                    cast_shadow=False,
                )
                for p in self.ghost.parts
            ]
        self.soles = []
        if content.contact is not None or content.foot_force_n is not None:
            self.soles = [
                scene.add_icosphere(f"/contacts/{side}", radius=SOLE_RADIUS_M, color=NO_CONTACT_RGB, cast_shadow=False)
                for side in ("left", "right")
            ]
        self.scan = None
        if content.scan_points_w is not None:
            pts = content.scan_points_w[0]
            self.scan = scene.add_point_cloud("/height_scan", pts, _height_colours(pts[:, 2]), point_size=0.03)
        self.human = HumanOverlay(scene, content) if content.targets_w is not None else None
        self.start_marker = None
        if content.valid_start is not None:
            self.start_marker = scene.add_icosphere("/start_frame", radius=0.05, color=VALID_RGB, cast_shadow=False)
        pelvis = self.robot.pelvis_w[0]
        server.initial_camera.position = tuple(pelvis + CAMERA_OFFSET_M)
        server.initial_camera.look_at = tuple(pelvis)

    def _ground_centre(self) -> tuple[float, float, float]:
        xy = self.robot.pelvis_w[:, :2].mean(0)
        return (float(xy[0]), float(xy[1]), 0.0)

    def show(self, frame: int) -> None:
        c, t = self.content, int(np.clip(frame, 0, self.content.num_frames - 1))
        for k, handle in enumerate(self.parts):
            handle.position, handle.wxyz = self.robot.pos_w[t, k], self.robot.wxyz[t, k]
        if self.ghost is not None:
            tg = min(t, len(self.ghost.pos_w) - 1)
            for k, handle in enumerate(self.ghost_parts):
                handle.position, handle.wxyz = self.ghost.pos_w[tg, k], self.ghost.wxyz[tg, k]
        for side, handle in enumerate(self.soles):
            handle.position = self.robot.feet_w[t, side] - np.array([0.0, 0.0, 0.03])
            on = c.contact[t, side] if c.contact is not None else c.foot_force_n[t, side] > 1.0
            handle.color = CONTACT_RGB if on else NO_CONTACT_RGB
        if self.scan is not None:
            pts = c.scan_points_w[t]
            self.scan.points, self.scan.colors = pts, _height_colours(pts[:, 2])
        if self.human is not None:
            self.human.show(t)
        if self.start_marker is not None:
            self.start_marker.position = self.robot.pelvis_w[t] + np.array([0.0, 0.0, 0.55])
            self.start_marker.color = VALID_RGB if c.valid_start[t] else INVALID_RGB

    def status(self, frame: int) -> str:
        """The side panel's line for ``frame``: time, start validity and bin, contacts, series values."""
        c, t = self.content, frame
        clip_frame = c.first_frame + t
        parts = [f"**frame {clip_frame}** ({clip_frame / c.fps:.2f} s; {t + 1} of {c.num_frames} shown)"]
        if c.valid_start is not None:
            bin_index = int(np.searchsorted(c.bin_start_frames, t, side="right")) - 1
            parts.append(f"start {'valid' if c.valid_start[t] else 'invalid'}, bin {bin_index}")
        if c.contact is not None:
            parts.append("contact " + "/".join("LR"[s] if c.contact[t, s] else "-" for s in range(2)))
        if c.foot_force_n is not None:
            parts.append(f"foot force L {c.foot_force_n[t, 0]:.0f} N, R {c.foot_force_n[t, 1]:.0f} N")
        for name, values in c.series.items():
            parts.append(f"{name} {values[min(t, len(values) - 1)]:.0f}")
        if c.reward_terms:
            step = {name: float(v[min(t, len(v) - 1)]) for name, v in c.reward_terms.items()}
            parts.append(f"reward {sum(step.values()):.2f}/s: " + ", ".join(f"{k} {v:.2f}" for k, v in step.items()))
        if c.end_frame is not None and c.end_reason is not None:
            parts.append(f"ends at frame {c.first_frame + c.end_frame}: {c.end_reason}")
        return "  \n".join(parts)


def playback_frame(anchor: tuple[float, int, float], now_s: float, fps: float, num_frames: int) -> tuple[int, float]:
    """The frame to show at ``now_s`` of a playback that showed frame ``anchor[1]`` at ``anchor[0]``
    at speed ``anchor[2]`` (wrapping at ``num_frames``), and when the next one is due (s)."""
    start_s, start_frame, speed = anchor
    elapsed = int((now_s - start_s) * fps * speed)
    return (start_frame + elapsed) % num_frames, start_s + (elapsed + 1) / (fps * speed)


class Timeline:
    """Play, pause, step, speed, a frame slider and a pelvis-following camera, for a live server."""

    def __init__(self, viewer: Viewer):
        self.viewer = viewer
        gui, n = viewer.server.gui, viewer.content.num_frames
        gui.add_markdown(f"**{viewer.content.title}**  \n" + "  \n".join(viewer.content.notes))
        self.playing = gui.add_checkbox("play", False)
        self.speed = gui.add_dropdown("speed", SPEEDS, initial_value="1")
        back, forward = gui.add_button("step back"), gui.add_button("step forward")
        self.frame = gui.add_slider("frame", 0, n - 1, 1, 0)
        self.follow = gui.add_checkbox("follow pelvis", True)
        self.info = gui.add_markdown(viewer.status(0))
        for name, values in viewer.content.series.items():
            x = np.arange(len(values), dtype=float)
            gui.add_uplot(
                (x, np.asarray(values, float)), ({"label": "frame"}, {"label": name, "stroke": "red"}), aspect=2.0
            )
        terms = viewer.content.reward_terms
        if terms:
            x = np.arange(len(next(iter(terms.values()))), dtype=float)
            lines = [{"label": name, "stroke": TERM_COLOURS[i % len(TERM_COLOURS)]} for i, name in enumerate(terms)]
            gui.add_uplot(
                (x, *(np.asarray(v, float) for v in terms.values())),
                ({"label": "frame"}, *lines),
                title="reward terms (weight x term, per step)",
                aspect=1.2,
            )
        back.on_click(lambda _: self._step(-1))
        forward.on_click(lambda _: self._step(1))
        self.frame.on_update(lambda _: self._moved())
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play_loop, daemon=True)
        self._thread.start()

    def _step(self, delta: int) -> None:
        self.playing.value = False
        self.frame.value = int(np.clip(self.frame.value + delta, 0, self.viewer.content.num_frames - 1))

    def _moved(self) -> None:
        t = int(self.frame.value)
        with self.viewer.server.atomic():
            self.viewer.show(t)
            self.info.content = self.viewer.status(t)
        if self.follow.value:
            pelvis = self.viewer.robot.pelvis_w[t]
            for client in self.viewer.server.get_clients().values():
                offset = np.asarray(client.camera.position) - np.asarray(client.camera.look_at)
                with client.atomic():
                    client.camera.look_at = tuple(pelvis)
                    client.camera.position = tuple(pelvis + offset)

    def _play_loop(self) -> None:
        """While "play" is ticked, show the frame that the wall-clock says (the clip's rate times the
        speed, from where play started or the slider was last moved; frames are skipped rather than
        slowing down when an update falls behind); wrap at the end."""
        n, fps = self.viewer.content.num_frames, self.viewer.content.fps
        anchor, shown = None, -1  # (wall-clock s, frame, speed) that playback counts from; the frame last set
        while not self._stop.is_set():
            if not self.playing.value:
                anchor = None
                time.sleep(0.02)
                continue
            now, frame, speed = time.perf_counter(), int(self.frame.value), float(self.speed.value)
            if anchor is None or anchor[2] != speed or frame != shown:
                anchor = (now, frame, speed)  # started, sped up or slowed, or the slider was moved
            shown, next_s = playback_frame(anchor, now, fps, n)
            if shown != frame:
                self.frame.value = shown
            time.sleep(max(0.0, min(0.05, next_s - time.perf_counter())))

    def stop(self) -> None:
        self._stop.set()


def quiet_server(host: str, port: int) -> viser.ViserServer:
    """A viser server without its banner (the caller prints the one line that matters)."""
    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, verbose=False)


def stop_quietly(server: viser.ViserServer) -> None:
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def start_server(content: ViewContent, host: str = "127.0.0.1", port: int = 8080) -> tuple[viser.ViserServer, Timeline]:
    """A live viewer of ``content`` on ``host:port`` (the caller keeps it running)."""
    server = quiet_server(host, port)
    viewer = Viewer(server, content)
    viewer.show(0)
    return server, Timeline(viewer)


def record(content: ViewContent, progress=None) -> bytes:
    """The scene at every frame, one frame period apart: viser's recording (``.viser`` bytes) of the
    whole clip. ``progress(frame)`` is called per frame."""
    server = quiet_server("127.0.0.1", 0)
    try:
        viewer = Viewer(server, content)
        viewer.show(0)
        serializer = server.get_scene_serializer()
        for t in range(content.num_frames):
            viewer.show(t)
            serializer.insert_sleep(1.0 / content.fps)
            if progress is not None:
                progress(t)
        return serializer.serialize()
    finally:
        stop_quietly(server)


def write_recording(data: bytes, path: Path) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


def write_html(data: bytes, out_dir: Path) -> list[Path]:
    """``out_dir``: ``index.html`` (viser's client with the recording inside: opens from the file
    itself), ``recording.viser`` and ``client.html`` (the bare client:
    ``client.html?playbackPath=recording.viser`` over any static file server)."""
    client = Path(viser.__file__).parent / "client" / "build" / "index.html"
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "index.html", out_dir / "recording.viser", out_dir / "client.html"]
    page = client.read_text()
    embed = f'<script>window.__VISER_EMBED_DATA__="{base64.b64encode(data).decode("ascii")}";</script>'
    head_end = page.index("</head>")
    with atomic_paths(*paths) as (index_tmp, rec_tmp, client_tmp):
        index_tmp.write_text(page[:head_end] + embed + page[head_end:])
        rec_tmp.write_bytes(data)
        client_tmp.write_text(page)
    return paths
