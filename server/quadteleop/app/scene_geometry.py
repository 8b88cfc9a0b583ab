"""The numbers behind the viser scene: the URDF as arrays, five-bar passive angles, link poses.

Everything here is plain numpy and runs without viser, so the scene's per-update work is a few
vectorised array operations rather than one transform helper per joint (the shared note
``loop-and-viser.md`` measured ``ViserUrdf.update_cfg`` at 19–32 ms a call).

Frames: link and visual poses are in the **base** frame (the scene parents them to a frame
that carries the base's world pose); the swing paths too. Quaternions are ``wxyz`` (viser's
order) unless a name says ``xyzw`` (pybullet's).

Example::

    >>> model = UrdfModel.from_urdf(generate_urdf())
    >>> q = model.joint_vector(stand_motor_angles())      # 20 angles, rad
    >>> T = model.link_poses(q)                            # (21, 4, 4) in the base frame
    >>> groups = model.visual_poses(T)                     # per shape: positions, wxyz
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from quadteleop.gait.trajectory import STANCE_U, bezier_foot, elliptic_foot
from quadteleop.robot.kinematics import FiveBarKinematics, leg_ik_3d
from quadteleop.robot.params import DEFAULT_PARAMS, LEG_NAMES, Stoch2Params, hip_position
from quadteleop.robot.urdf import MOTOR_JOINTS

HALF_PI = 0.5 * math.pi
SHAPES = ("box", "cylinder", "sphere")


def _vec(text: str | None, n: int, default: float = 0.0) -> np.ndarray:
    if not text:
        return np.full(n, default)
    return np.array([float(x) for x in text.split()], dtype=float)


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF roll-pitch-yaw (rad, fixed axes x, y, z) as a 3 × 3 rotation matrix."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _origin(el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = rpy_matrix(*_vec(el.get("rpy"), 3))
        T[:3, 3] = _vec(el.get("xyz"), 3)
    return T


def matrix_to_wxyz(R: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices → (N, 4) unit quaternions ``wxyz`` (w ≥ 0), vectorised."""
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    # magnitudes of each component, then signs from the off-diagonal terms of the largest
    w = np.sqrt(np.maximum(0.0, 1.0 + m00 + m11 + m22)) / 2.0
    x = np.sqrt(np.maximum(0.0, 1.0 + m00 - m11 - m22)) / 2.0
    y = np.sqrt(np.maximum(0.0, 1.0 - m00 + m11 - m22)) / 2.0
    z = np.sqrt(np.maximum(0.0, 1.0 - m00 - m11 + m22)) / 2.0
    x = np.copysign(x, R[:, 2, 1] - R[:, 1, 2])
    y = np.copysign(y, R[:, 0, 2] - R[:, 2, 0])
    z = np.copysign(z, R[:, 1, 0] - R[:, 0, 1])
    q = np.stack([w, x, y, z], axis=1)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    """One quaternion (x, y, z, w), pybullet's order, normalised here → 3 × 3 matrix."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


@dataclass
class ShapeGroup:
    """All visuals of one primitive kind: drawn as one batched mesh of a unit shape."""

    kind: str  # "box" (unit cube), "cylinder" (radius 1, height 1 along z), "sphere" (radius 1)
    link: np.ndarray  # (N,) link index of each visual
    origin: np.ndarray  # (N, 4, 4) visual origin in its link's frame
    scales: np.ndarray  # (N, 3) per-axis scale of the unit shape (m)
    colors: np.ndarray  # (N, 3) uint8


@dataclass
class UrdfModel:
    """A URDF's revolute tree as index arrays, for vectorised forward kinematics."""

    links: list[str]
    joints: list[str]
    joint_parent: np.ndarray  # (J,) link index
    joint_child: np.ndarray  # (J,) link index
    joint_origin: np.ndarray  # (J, 4, 4)
    joint_axis: np.ndarray  # (J, 3) unit
    #: joints grouped by depth below the root: each level's parents are posed by the last
    levels: list[np.ndarray]
    groups: list[ShapeGroup] = field(default_factory=list)

    @classmethod
    def from_urdf(cls, text: str) -> UrdfModel:
        """Parse URDF text (revolute and fixed joints, box/cylinder/sphere visuals)."""
        root = ET.fromstring(text)
        colors = {}
        for mat in root.iter("material"):
            c = mat.find("color")
            if mat.get("name") and c is not None:
                colors[mat.get("name")] = _vec(c.get("rgba"), 4, 1.0)[:3]
        links = [lk.get("name") for lk in root.findall("link")]
        index = {name: i for i, name in enumerate(links)}
        joints, parent, child, origin, axis = [], [], [], [], []
        for j in root.findall("joint"):
            if j.get("type") not in ("revolute", "continuous", "fixed"):
                raise ValueError(f"joint {j.get('name')}: type {j.get('type')} not supported")
            joints.append(j.get("name"))
            parent.append(index[j.find("parent").get("link")])
            child.append(index[j.find("child").get("link")])
            origin.append(_origin(j.find("origin")))
            a = np.zeros(3) if j.get("type") == "fixed" else _vec(
                j.find("axis").get("xyz") if j.find("axis") is not None else None, 3, 0.0)
            if j.get("type") != "fixed" and not a.any():
                a = np.array([1.0, 0.0, 0.0])  # URDF's default axis
            axis.append(a / (np.linalg.norm(a) or 1.0))
        parent_a, child_a = np.array(parent), np.array(child)
        # depth of each link below the root (the link no joint points to)
        depth = {i: 0 for i in range(len(links)) if i not in set(child)}
        remaining = list(range(len(joints)))
        levels: list[list[int]] = []
        while remaining:
            level = [k for k in remaining if parent[k] in depth]
            if not level:
                raise ValueError("the URDF's joints do not form a tree")
            for k in level:
                depth[child[k]] = len(levels) + 1
            levels.append(level)
            remaining = [k for k in remaining if k not in level]
        model = cls(links, joints, parent_a, child_a, np.array(origin), np.array(axis),
                    [np.array(lv) for lv in levels])
        model.groups = _shape_groups(root, index, colors)
        return model

    @property
    def root(self) -> int:
        """Index of the root link (the base)."""
        return next(i for i in range(len(self.links)) if i not in set(self.joint_child.tolist()))

    def joint_vector(self, angles: dict[str, float]) -> np.ndarray:
        """(J,) joint angles in this model's order from a name → angle (rad) dict (0 if absent)."""
        return np.array([float(angles.get(name, 0.0)) for name in self.joints])

    def link_poses(self, q: np.ndarray) -> np.ndarray:
        """(L, 4, 4) pose of every link in the root's frame for joint angles ``q`` (J,), rad."""
        a = self.joint_axis
        s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
        K = np.zeros((len(q), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
        motion = np.zeros((len(q), 4, 4))
        motion[:, :3, :3] = np.eye(3) + s * K + (1.0 - c) * (K @ K)  # Rodrigues
        motion[:, 3, 3] = 1.0
        local = self.joint_origin @ motion
        T = np.empty((len(self.links), 4, 4))
        T[self.root] = np.eye(4)
        for level in self.levels:
            T[self.joint_child[level]] = T[self.joint_parent[level]] @ local[level]
        return T

    def visual_poses(self, T: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per shape group: ((N, 3) positions, (N, 4) wxyz), float32, in the root's frame."""
        out = []
        for g in self.groups:
            V = T[g.link] @ g.origin
            out.append((V[:, :3, 3].astype(np.float32),
                        matrix_to_wxyz(V[:, :3, :3]).astype(np.float32)))
        return out


def _shape_groups(root: ET.Element, index: dict[str, int], colors: dict) -> list[ShapeGroup]:
    rows: dict[str, list] = {k: [] for k in SHAPES}
    for lk in root.findall("link"):
        for vis in lk.findall("visual"):
            geom = vis.find("geometry")
            shape = geom[0] if geom is not None and len(geom) else None
            if shape is None or shape.tag not in SHAPES:
                continue
            if shape.tag == "box":
                scale = _vec(shape.get("size"), 3, 0.01)
            elif shape.tag == "cylinder":
                r, length = float(shape.get("radius")), float(shape.get("length"))
                scale = np.array([r, r, length])
            else:
                scale = np.full(3, float(shape.get("radius")))
            mat = vis.find("material")
            rgb = colors.get(mat.get("name") if mat is not None else None, np.full(3, 0.7))
            rows[shape.tag].append((index[lk.get("name")], _origin(vis.find("origin")), scale,
                                    np.clip(np.round(rgb * 255), 0, 255).astype(np.uint8)))
    return [
        ShapeGroup(kind, np.array([r[0] for r in rs]), np.array([r[1] for r in rs]),
                   np.array([r[2] for r in rs]), np.array([r[3] for r in rs]))
        for kind, rs in rows.items() if rs
    ]


class FiveBarPassive:
    """Passive knee and coupler angles (rad) of the four five-bars from their motor angles.

    The closed loop's forward kinematics, vectorised over legs: the knee K hangs ``l1`` from
    motor 1, the crank tip D ``l4`` from motor 2; the coupler point C is ``coupler_offset``
    from K and ``l5`` from D, on the side the assembly mode fixes (taken from
    :class:`~quadteleop.robot.kinematics.FiveBarKinematics` at a reference stance).
    Angles follow :class:`~quadteleop.robot.kinematics.LegSolution`: knee = lower link's
    planar angle minus the upper link's, coupler = coupler's planar angle minus the crank's.
    """

    def __init__(self, params: Stoch2Params = DEFAULT_PARAMS) -> None:
        self.p = params.leg
        self.kin = FiveBarKinematics(params.leg)
        self.a = np.array(self.kin.a)
        self.b = np.array(self.kin.b)
        ref = self.kin.ik(0.0, -0.2)
        self.side = 1.0
        k1, _ = self(np.array([ref.motor1]), np.array([ref.motor2]))
        if abs(_wrap(k1[0] - ref.knee)) > 1e-6:
            self.side = -1.0

    def __call__(self, motor1: np.ndarray, motor2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(knee, coupler) arrays for motor angle arrays (joint convention, rad).

        A configuration that cannot close (never on the real robot) gives the tangent
        solution instead of NaN.
        """
        p = self.p
        q1, q2 = np.asarray(motor1) - HALF_PI, np.asarray(motor2) - HALF_PI
        kx, ku = self.a[0] + p.l1 * np.cos(q1), self.a[1] + p.l1 * np.sin(q1)
        dx, du = self.b[0] + p.l4 * np.cos(q2), self.b[1] + p.l4 * np.sin(q2)
        # circle about D (radius l5) meets the circle about K (radius coupler_offset)
        ex, eu = kx - dx, ku - du
        d = np.maximum(np.hypot(ex, eu), 1e-9)
        r0, r1 = p.l5, p.coupler_offset
        along = (r0 * r0 - r1 * r1 + d * d) / (2.0 * d)
        h = np.sqrt(np.maximum(r0 * r0 - along * along, 0.0))
        mx, mu = dx + along * ex / d, du + along * eu / d
        cx, cu = mx - self.side * h * eu / d, mu + self.side * h * ex / d
        lower = np.arctan2(cu - ku, cx - kx) + p.coupler_angle
        coupler = np.arctan2(cu - du, cx - dx)
        return _wrap(lower - q1), _wrap(coupler - q2)


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def stand_motor_angles(params: Stoch2Params = DEFAULT_PARAMS) -> np.ndarray:
    """The 12 motor angles (rad, order of ``MOTOR_JOINTS``) of the standing pose."""
    abd, sol = leg_ik_3d((0.0, 0.0, STANCE_U), FiveBarKinematics(params.leg), params)
    return np.array([abd, sol.motor1, sol.motor2] * len(LEG_NAMES))


def all_joint_angles(motors: np.ndarray, passive: FiveBarPassive) -> dict[str, float]:
    """Name → angle (rad) for the 12 motors and the 8 passive joints they imply."""
    m = np.asarray(motors, dtype=float).reshape(len(LEG_NAMES), 3)
    knee, coupler = passive(m[:, 1], m[:, 2])
    out = dict(zip(MOTOR_JOINTS, m.ravel().tolist()))
    for k, leg in enumerate(LEG_NAMES):
        out[f"{leg}_knee"] = float(knee[k])
        out[f"{leg}_coupler"] = float(coupler[k])
    return out


def swing_segments(controller, v_hat: float, r_hat: float, samples: int = 24,
                   params: Stoch2Params = DEFAULT_PARAMS) -> np.ndarray:
    """Each foot's swing path for a command, as (4·(samples−1), 2, 3) segments (m, base frame);
    ``samples`` points per leg at phases ``linspace(0, 0.5, samples)``.

    ``controller`` is a :class:`~quadteleop.gait.controller.GaitController`; its per-leg
    (ψ, step length, weights) for the command give the curve the controller follows: the
    Bézier (or elliptic) swing in the leg's plane turned by ψ about the hip's z axis, offset
    by the hip's position. The foot point is the foot sphere's centre.
    """
    legs = controller._legs_for(float(v_hat), float(r_hat))
    # phase 0.5 is the swing's end: bezier_foot gives it from the stance line, continuously
    phases = np.linspace(0.0, 0.5, samples)
    out = []
    for k, (psi, sl, weights) in enumerate(legs):
        if controller.kind == "elliptic":
            pts = [elliptic_foot(float(ph), sl) for ph in phases]
        else:
            pts = [bezier_foot(float(ph), sl, weights) for ph in phases]
        xu = np.array(pts)
        hip = np.array(hip_position(params, LEG_NAMES[k]))
        xyz = np.stack([xu[:, 0] * math.cos(psi), xu[:, 0] * math.sin(psi), xu[:, 1]], axis=1)
        xyz = xyz + hip
        out.append(np.stack([xyz[:-1], xyz[1:]], axis=1))
    return np.concatenate(out).astype(np.float32)


class BaseTrail:
    """The base's path over the last ``seconds``, as a fixed-size set of line segments.

    Points are kept every ``spacing`` seconds of state time, and the newest position ends
    the line; :meth:`add` says when the
    drawing is due again (every ``redraw`` seconds, or after a reset when time goes back).
    The segments lie ``height`` above the ground (the base's x, y), and their number never
    changes: unused ones collapse onto the oldest point, so the scene sends only points.
    """

    def __init__(self, seconds: float = 10.0, spacing: float = 0.05, redraw: float = 0.2,
                 height: float = 0.003) -> None:
        self.seconds, self.spacing, self.redraw, self.height = seconds, spacing, redraw, height
        self.points = int(round(seconds / spacing)) + 1
        self._xy: list[tuple[float, float]] = []
        self._t: list[float] = []
        self._head: tuple[float, float] | None = None  # the newest position, always drawn
        self._drawn = -math.inf

    def add(self, t: float, pos: np.ndarray) -> bool:
        """Record the base at state time ``t`` (s), world ``pos`` (m); True if a redraw is due."""
        if not math.isfinite(t):
            return False
        reset = bool(self._t) and t < self._t[-1]
        if reset:
            self._xy.clear()
            self._t.clear()
        self._head = (float(pos[0]), float(pos[1]))
        if not self._t or t - self._t[-1] >= self.spacing:
            self._xy.append((float(pos[0]), float(pos[1])))
            self._t.append(t)
        cut = 0
        while cut < len(self._t) and t - self._t[cut] > self.seconds:
            cut += 1
        if cut:
            del self._xy[:cut], self._t[:cut]
        if not reset and 0.0 <= t - self._drawn < self.redraw:
            return False
        self._drawn = t
        return True

    def span(self) -> float:
        """Seconds of state time the kept points cover."""
        return self._t[-1] - self._t[0] if self._t else 0.0

    def segments(self) -> np.ndarray | None:
        """(points − 1, 2, 3) float32 segments, or None with fewer than two points."""
        kept = self._xy[-(self.points - 1):]
        if self._head is not None and (not kept or kept[-1] != self._head):
            kept = kept + [self._head]
        if len(kept) < 2:
            return None
        xy = np.array(kept, dtype=np.float32)
        full = np.empty((self.points, 3), np.float32)
        full[: self.points - len(xy), :2] = xy[0]
        full[self.points - len(xy):, :2] = xy
        full[:, 2] = self.height
        return np.stack([full[:-1], full[1:]], axis=1)
