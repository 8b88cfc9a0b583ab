"""The viser 3-D scene: the robot posed from the loop's state, its foot paths and trail.

:class:`RobotScene` runs a ``viser.ViserServer`` and one daemon thread that poses the scene at
``rate_hz`` from the newest state that :meth:`RobotScene.push` stored (the loop's reader
thread pushes at 50 Hz; a push is one attribute store, no viser call).

What the scene shows:

* the robot from the generated URDF (:func:`quadteleop.robot.urdf.generate_urdf`): its
  primitives drawn as three batched meshes (boxes, cylinders, spheres) under one frame that
  carries the base's world pose. The 8 passive five-bar angles are computed from the 12
  motor angles (:class:`~quadteleop.app.scene_geometry.FiveBarPassive`), so the hardware
  bridge's 12 motors are enough. One update is 8 handle assignments and ~0.3 ms of numpy,
  where ``ViserUrdf.update_cfg`` took 19–32 ms on this machine;
* a ground grid; each foot's swing path for the current filtered command (the Bézier the
  gait controller follows), redrawn only when the command changes by more than
  ``SWING_REDRAW``; the base's path over the last 10 s (:class:`BaseTrail`);
* a camera per client that starts ``CAMERA_OFFSET`` behind and above the robot and then
  moves with it (keeping whatever orbit the user chose);
* no share button, a small collapsed control panel. Nothing is fetched from outside the host.

Example::

    >>> scene = RobotScene(port=8080)
    >>> scene.start()
    >>> scene.push({"t": 0.0, "base_pos": [0, 0, 0.26], "base_quat": [0, 0, 0, 1],
    ...             "joints": [0.0] * 12, "filtered": {"v": 0.0, "r": 0.0}})
    >>> time.sleep(0.1)            # the scene thread poses it within one period
    >>> scene.base_position()
    (0.0, 0.0, 0.26)
    >>> scene.stop()
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections import deque
from typing import Any

import numpy as np

from quadteleop.app.scene_geometry import (
    BaseTrail,
    FiveBarPassive,
    UrdfModel,
    all_joint_angles,
    stand_motor_angles,
    swing_segments,
    xyzw_to_matrix,
)
from quadteleop.app.scene_meshes import UNIT_MESHES
from quadteleop.gait.controller import STAND_DEADBAND, GaitController
from quadteleop.gait.trajectory import STANCE_U
from quadteleop.robot.params import DEFAULT_PARAMS, LEG_NAMES, Stoch2Params
from quadteleop.robot.urdf import generate_urdf

#: camera start, in the robot's heading frame (m): behind, to the left, above
CAMERA_OFFSET = (-1.0, -0.6, 0.55)
#: a camera follows once the base has moved this far from where it last looked (m)
FOLLOW_STEP = 0.005
#: wall time per update spent moving cameras, beyond the first (s)
CAMERA_BUDGET = 0.0015
#: redraw the swing paths when the filtered command moves by more than this (normalised)
SWING_REDRAW = 0.02
SWING_SAMPLES = 24
LEG_COLORS = {"fl": (230, 60, 60), "fr": (60, 160, 230), "bl": (240, 170, 30), "br": (70, 190, 90)}
TRAIL_COLOR = (250, 120, 20)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _finite(value: Any, n: int) -> np.ndarray | None:
    """``value`` as a float array of length n if it is one and every entry is finite."""
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None
    return a if a.shape == (n,) and np.all(np.isfinite(a)) else None


def _command(state: dict) -> tuple[float, float] | None:
    f = state.get("filtered")
    if not isinstance(f, dict):
        return None
    try:
        v, r = float(f.get("v", 0.0)), float(f.get("r", 0.0))
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(v) and math.isfinite(r)):
        return None
    return max(-1.0, min(1.0, v)), max(-1.0, min(1.0, r))


class RobotScene:
    """The viser scene of the robot, posed from pushed state dicts on its own thread."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, gait: str = "learned",
                 rate_hz: float = 30.0, params: Stoch2Params = DEFAULT_PARAMS) -> None:
        if not (0.5 <= rate_hz <= 120.0):
            raise ValueError(f"scene rate must be within 0.5 to 120 Hz, got {rate_hz}")
        self.host, self.requested_port, self.rate_hz = host, int(port), float(rate_hz)
        self.params = params
        self.model = UrdfModel.from_urdf(generate_urdf(params))
        self.passive = FiveBarPassive(params)
        #: a controller of our own, only for its per-leg plane angles, steps and weights
        self.controller = GaitController(gait, params=params)
        self.server: Any = None
        self.port: int | None = None
        self._latest: dict | None = None
        self._posed: dict | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()  # guards the handles between the scene thread and stop()
        # last good values, used for missing or bad fields
        self._pos = np.array([0.0, 0.0, -STANCE_U + params.foot_radius])
        self._quat = np.array([0.0, 0.0, 0.0, 1.0])
        self._joints = stand_motor_angles(params)
        self._trail = BaseTrail()
        self._swing_cmd: tuple[float, float] | None = None
        self._cam_targets: dict[Any, np.ndarray] = {}  # client id -> where its camera looks
        self._costs: deque[float] = deque(maxlen=2000)  # wall s per update
        self._cpu: deque[float] = deque(maxlen=2000)  # this thread's CPU s per update
        self._updates = 0
        self._errors = 0
        self._last_error: str | None = None

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Start the viser server on (host, port) and the posing thread."""
        import viser  # the web process imports viser only when a scene is wanted

        if self.server is not None:
            raise RuntimeError("scene already started")
        server = viser.ViserServer(host=self.host, port=self.requested_port, verbose=False)
        port = int(server.get_port())
        if self.requested_port and port != self.requested_port:
            # viser moves to the next free port on its own; the page would embed the wrong one
            server.stop()
            raise OSError(f"viser port {self.requested_port} on {self.host} is in use "
                          f"(another server?): choose another with --viser-port")
        self.server, self.port = server, port
        self._build()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="viser-scene", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the posing thread and the viser server (its port is free afterwards)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        with self._lock:
            server, self.server = self.server, None
        if server is not None:
            server.stop()

    def __enter__(self) -> RobotScene:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- the loop's side ---------------------------------------------------------------------
    def push(self, state: dict) -> None:
        """Store the newest state (called at 50 Hz from the loop's reader thread; O(1))."""
        self._latest = state

    # -- read-back ---------------------------------------------------------------------------
    def base_position(self) -> tuple[float, float, float]:
        """The robot base's world position (m) as the scene's own handle holds it."""
        if self.server is None:
            raise RuntimeError("scene not started")
        p = self._base.position
        return (float(p[0]), float(p[1]), float(p[2]))

    @property
    def url(self) -> str:
        """The viser client's address."""
        return f"http://{self.host}:{self.port}/"

    @property
    def stats(self) -> dict:
        """Updates done, their cost over the last 2000 (wall ms: mean, p50, p99, max; and the
        scene thread's own CPU ms: cpu_mean_ms, cpu_p99_ms), errors, connected clients.

        Wall time includes waiting for the GIL and the cores; CPU time is the work itself."""
        costs = np.array(self._costs) * 1e3
        cpu = np.array(self._cpu) * 1e3
        server = self.server
        return {
            "updates": self._updates,
            "rate_hz": self.rate_hz,
            "mean_ms": float(costs.mean()) if costs.size else None,
            "p50_ms": float(np.percentile(costs, 50)) if costs.size else None,
            "p99_ms": float(np.percentile(costs, 99)) if costs.size else None,
            "max_ms": float(costs.max()) if costs.size else None,
            "cpu_mean_ms": float(cpu.mean()) if cpu.size else None,
            "cpu_p99_ms": float(np.percentile(cpu, 99)) if cpu.size else None,
            "errors": self._errors,
            "last_error": self._last_error,
            "clients": len(server.get_clients()) if server is not None else 0,
        }

    # -- building ----------------------------------------------------------------------------
    def _build(self) -> None:
        server = self.server
        server.gui.configure_theme(show_share_button=False, control_width="small",
                                   show_logo=False, dark_mode=True)
        server.gui.main_panel.minimize()
        server.scene.set_up_direction("+z")
        server.scene.add_grid("/ground", width=20.0, height=20.0, plane="xy", cell_size=0.1,
                              section_size=1.0, cell_color=(90, 90, 100),
                              section_color=(150, 150, 170))
        self._base = server.scene.add_frame("/robot", show_axes=False,
                                            position=self._pos,
                                            wxyz=self._wxyz(self._quat))
        T = self.model.link_poses(self.model.joint_vector(
            all_joint_angles(self._joints, self.passive)))
        self._shapes = []
        for group, (pos, wxyz) in zip(self.model.groups, self.model.visual_poses(T)):
            verts, faces = UNIT_MESHES[group.kind]()
            self._shapes.append(server.scene.add_batched_meshes_simple(
                f"/robot/{group.kind}", verts, faces, batched_wxyzs=wxyz,
                batched_positions=pos, batched_scales=group.scales.astype(np.float32),
                batched_colors=group.colors, flat_shading=False))
        n_seg = SWING_SAMPLES  # per leg (SWING_SAMPLES + 1 points)
        colors = np.repeat(np.array([LEG_COLORS[leg] for leg in LEG_NAMES], dtype=np.uint8),
                           n_seg, axis=0)
        self._swing = server.scene.add_line_segments(
            "/robot/swing", points=np.zeros((len(LEG_NAMES) * n_seg, 2, 3), np.float32),
            colors=np.repeat(colors[:, None, :], 2, axis=1), thickness=0.004, visible=False)
        self._trail_line = server.scene.add_line_segments(
            "/trail", points=np.zeros((self._trail.points - 1, 2, 3), np.float32),
            colors=np.full((self._trail.points - 1, 2, 3), TRAIL_COLOR, np.uint8), thickness=0.006,
            visible=False)
        cam_pos, look = self._camera_for(self._pos, self._quat)
        server.initial_camera.position = cam_pos
        server.initial_camera.look_at = look
        server.on_client_connect(self._on_connect)

    @staticmethod
    def _wxyz(xyzw: np.ndarray) -> np.ndarray:
        return np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])

    def _camera_for(self, pos: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(camera position, look-at) ``CAMERA_OFFSET`` behind the robot in its heading (m)."""
        R = xyzw_to_matrix(quat)
        yaw = math.atan2(R[1, 0], R[0, 0])
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy, oz = CAMERA_OFFSET
        look = np.array([pos[0], pos[1], max(pos[2], 0.0)])
        return look + np.array([c * ox - s * oy, s * ox + c * oy, oz]), look

    def _on_connect(self, client: Any) -> None:
        """A new browser: put its camera behind the robot (viser's thread pool)."""
        try:
            cam_pos, look = self._camera_for(self._pos, self._quat)
            client.camera.position = cam_pos
            client.camera.look_at = look
            self._cam_targets[client.client_id] = look
        except Exception as exc:  # a client that left already, or a camera not yet reported
            self._last_error = f"camera of a new client: {exc!r}"

    # -- posing ------------------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        deadline = time.monotonic()
        while not self._stop.is_set():
            deadline += period
            state = self._latest
            if state is not None and state is not self._posed:
                self._posed = state
                try:
                    with self._lock:
                        if self.server is None:
                            break
                        self.pose(state)
                except Exception as exc:  # a bad state never kills the thread
                    self._errors += 1
                    self._last_error = repr(exc)
            now = time.monotonic()
            if now > deadline + period:  # fell behind: skip, don't catch up in a burst
                deadline = now
            self._stop.wait(max(0.0, deadline - now))

    def pose(self, state: dict) -> None:
        """Pose the scene from one state dict (the scene thread calls this; timed in stats)."""
        t0, c0 = time.perf_counter(), time.thread_time()
        if not isinstance(state, dict):
            raise TypeError(f"state must be a dict, got {type(state).__name__}")
        pos = _finite(state.get("base_pos"), 3)
        if pos is not None:
            self._pos = pos
        quat = _finite(state.get("base_quat"), 4)
        if quat is not None and np.linalg.norm(quat) > 1e-6:
            self._quat = quat / np.linalg.norm(quat)
        joints = _finite(state.get("joints"), 12)
        if joints is not None:
            self._joints = joints
        q = self.model.joint_vector(all_joint_angles(self._joints, self.passive))
        visuals = self.model.visual_poses(self.model.link_poses(q))
        server = self.server
        with server.atomic():
            self._base.position = self._pos
            self._base.wxyz = self._wxyz(self._quat)
            for handle, (p, w) in zip(self._shapes, visuals):
                handle.batched_positions = p
                handle.batched_wxyzs = w
        self._update_trail(state.get("t"))
        self._update_swing(_command(state))
        self._follow()
        self._costs.append(time.perf_counter() - t0)
        self._cpu.append(time.thread_time() - c0)
        self._updates += 1

    def _update_trail(self, t: Any) -> None:
        try:
            t = float(t)
        except (TypeError, ValueError):
            return
        if not self._trail.add(t, self._pos):
            return
        segments = self._trail.segments()
        if segments is None:
            self._trail_line.visible = False
            return
        self._trail_line.points = segments
        self._trail_line.visible = True

    def _update_swing(self, cmd: tuple[float, float] | None) -> None:
        if cmd is None:
            return
        walking = abs(cmd[0]) >= STAND_DEADBAND
        if not walking:
            self._swing.visible = False
            self._swing_cmd = None
            return
        last = self._swing_cmd
        if last is None or max(abs(cmd[0] - last[0]), abs(cmd[1] - last[1])) > SWING_REDRAW:
            self._swing.points = swing_segments(self.controller, cmd[0], cmd[1],
                                                SWING_SAMPLES + 1, self.params)
            self._swing_cmd = cmd
        self._swing.visible = True

    def _follow(self) -> None:
        """Keep the clients' cameras looking at the base, each at the orbit its user chose.

        Absolute, not incremental (a client's camera reports arrive late, so adding deltas to
        them would fall behind). One camera move costs ~0.7 ms of viser's camera maths, so
        the clients that lag most are moved first, within ``CAMERA_BUDGET`` per update
        (at least one): with a few viewers every camera moves every update; with many, each
        moves every few updates."""
        target = np.array([self._pos[0], self._pos[1], max(float(self._pos[2]), 0.0)])
        clients = self.server.get_clients()
        for gone in set(self._cam_targets) - set(clients):
            self._cam_targets.pop(gone, None)
        lagging = []
        for cid, client in clients.items():
            last = self._cam_targets.get(cid)
            lag = math.inf if last is None else float(np.abs(target - last).max())
            if lag >= FOLLOW_STEP:
                lagging.append((lag, cid, client))
        lagging.sort(key=lambda item: item[0], reverse=True)
        t0 = time.perf_counter()
        for k, (_, cid, client) in enumerate(lagging):
            if k and time.perf_counter() - t0 > CAMERA_BUDGET:
                break
            try:
                cam = client.camera
                offset = np.asarray(cam.position) - np.asarray(cam.look_at)
                if not np.all(np.isfinite(offset)) or np.linalg.norm(offset) < 1e-3:
                    continue
                with client.atomic():  # one wake-up of viser's loop for both messages
                    cam.position = target + offset  # moves the look-at by the same amount
                    cam.look_at = target  # a no-op unless the orbit changed meanwhile
                self._cam_targets[cid] = target
            except Exception:  # a client that is leaving
                continue


def scene_update_cost(n: int = 300, port: int | None = None, browsers: int = 0,
                      pace_hz: float | None = 30.0) -> dict:
    """Cost (ms) of one scene update over ``n`` walking states, with ``browsers`` headless
    Chromium viewers: see :func:`quadteleop.app.scene_bench.scene_update_cost`."""
    from quadteleop.app.scene_bench import scene_update_cost as measure

    return measure(n, port, browsers, pace_hz)
