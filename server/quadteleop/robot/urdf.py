"""Generate the Stoch 2 URDF from :class:`~quadteleop.robot.params.Stoch2Params`.

No hand-edited URDF and no meshes: every link is a primitive (box, cylinder, sphere) sized
from the parameter set. The five-bar is a kinematic tree in URDF (upper + lower link on
motor 1, crank + coupler on motor 2); the loop is closed by the simulator with a
point-to-point constraint between the coupler's tip and the lower link's coupler point
(:func:`coupler_points`). The same file loads in pybullet and in yourdfpy.

Example::

    >>> from quadteleop.robot.urdf import write_urdf
    >>> path = write_urdf("/tmp/stoch2.urdf")
"""

from __future__ import annotations

import math
import tempfile
from functools import lru_cache
from pathlib import Path
from xml.sax.saxutils import quoteattr

from quadteleop.robot.kinematics import FiveBarKinematics, Workspace
from quadteleop.robot.params import DEFAULT_PARAMS, LEG_NAMES, Stoch2Params, hip_position

#: Actuated joints of one leg, in the order of every 12-vector in the project.
LEG_MOTORS: tuple[str, str, str] = ("abd", "motor1", "motor2")
#: All 12 actuated joints: fl_abd, fl_motor1, fl_motor2, fr_abd, ...
MOTOR_JOINTS: tuple[str, ...] = tuple(f"{leg}_{m}" for leg in LEG_NAMES for m in LEG_MOTORS)
#: The passive joints of the five-bars.
PASSIVE_JOINTS: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in ("knee", "coupler"))
LIMIT_MARGIN = 0.35  # rad added around the motor range the work-space needs
LINK_RADIUS = 0.008


def _fmt(*v: float) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _inertial(mass: float, ixx: float, iyy: float, izz: float, xyz=(0.0, 0.0, 0.0)) -> str:
    return (
        f'<inertial><origin xyz="{_fmt(*xyz)}" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'
        "</inertial>"
    )


def _box_inertial(
    mass: float, sx: float, sy: float, sz: float, xyz=(0.0, 0.0, 0.0), rotor_x: float = 0.0
) -> str:
    return _inertial(
        mass,
        mass * (sy * sy + sz * sz) / 12.0 + rotor_x,
        mass * (sx * sx + sz * sz) / 12.0 + rotor_x / 2,
        mass * (sx * sx + sy * sy) / 12.0 + rotor_x / 2,
        xyz,
    )


def _rod(
    name: str,
    mass: float,
    length: float,
    color: str,
    extra: str = "",
    rotor: float = 0.0,
    collide: bool = False,
) -> str:
    """A link whose body is a cylinder hanging along -z from its joint.

    ``rotor`` (kg m^2) is a motor's reflected inertia about the joint axis (y), added as a thin
    disc would (J about y, J/2 about x and z) so the tensor stays physical. ``collide`` adds
    the cylinder as a collision shape (off by default: only the chassis box and the foot
    spheres touch the ground, which keeps contact handling cheap).
    """
    r = LINK_RADIUS
    i_perp = mass * (3 * r * r + length * length) / 12.0
    i_axis = mass * r * r / 2.0
    geom = f'<cylinder radius="{r}" length="{length:.6g}"/>'
    origin = f'<origin xyz="0 0 {-length / 2:.6g}" rpy="0 0 0"/>'
    return (
        f"<link name={quoteattr(name)}>"
        + _inertial(mass, i_perp + rotor / 2, i_perp + rotor, i_axis + rotor / 2,
                    (0.0, 0.0, -length / 2))
        + f'<visual>{origin}<geometry>{geom}</geometry><material name="{color}"/></visual>'
        + (f"<collision>{origin}<geometry>{geom}</geometry></collision>" if collide else "")
        + extra
        + "</link>"
    )


def _joint(name, parent, child, xyz, axis, lower, upper, effort, velocity) -> str:
    return (
        f'<joint name={quoteattr(name)} type="revolute"><parent link={quoteattr(parent)}/>'
        f"<child link={quoteattr(child)}/>"
        f'<origin xyz="{_fmt(*xyz)}" rpy="0 0 0"/><axis xyz="{_fmt(*axis)}"/>'
        f'<limit lower="{lower:.6g}" upper="{upper:.6g}" effort="{effort:.6g}" '
        f'velocity="{velocity:.6g}"/><dynamics damping="0" friction="0"/></joint>'
    )


def coupler_points(params: Stoch2Params = DEFAULT_PARAMS) -> tuple[tuple, tuple]:
    """Loop-closure points: (on the lower link, on the coupler), each in its link's frame."""
    leg = params.leg
    ca = leg.coupler_angle
    on_lower = (-leg.coupler_offset * math.sin(ca), 0.0, -leg.coupler_offset * math.cos(ca))
    on_coupler = (0.0, 0.0, -leg.l5)
    return on_lower, on_coupler


@lru_cache(maxsize=8)
def joint_ranges(params: Stoch2Params = DEFAULT_PARAMS) -> dict[str, tuple[float, float]]:
    """Per-joint (lower, upper) limits in rad: the work-space's range plus a margin."""
    kin = FiveBarKinematics(params.leg)
    sols = [kin.ik(float(x), float(u)) for x, u in Workspace(params.workspace).grid(21)]
    out = {"abd": (-params.abd_limit, params.abd_limit)}
    for key in ("motor1", "motor2", "knee", "coupler"):
        vals = [getattr(s, key) for s in sols]
        out[key] = (min(vals) - LIMIT_MARGIN, max(vals) + LIMIT_MARGIN)
    return out


def generate_urdf(params: Stoch2Params = DEFAULT_PARAMS) -> str:
    """The URDF text of the whole robot."""
    m = params.mass
    leg = params.leg
    lim = joint_ranges(params)
    tau, vel = params.torque_limit, params.motor_velocity_limit
    sx, sy, sz = params.chassis_size
    parts = [
        '<?xml version="1.0"?>',
        '<robot name="stoch2">',
        '<material name="body"><color rgba="0.15 0.35 0.75 1"/></material>',
        '<material name="motor"><color rgba="0.2 0.2 0.2 1"/></material>',
        '<material name="link"><color rgba="0.85 0.85 0.85 1"/></material>',
        '<material name="foot"><color rgba="0.9 0.3 0.1 1"/></material>',
        '<link name="base">'
        + _box_inertial(m.base, sx, sy, sz)
        + f'<visual><geometry><box size="{_fmt(sx, sy, sz)}"/></geometry>'
        '<material name="body"/></visual>'
        + f'<collision><geometry><box size="{_fmt(sx, sy, sz)}"/></geometry></collision>'
        "</link>",
    ]
    hip_box = (0.07, 0.05, 0.06)
    hip_com = (leg.motor_spacing / 2, 0.0, -leg.motor_drop)
    foot = (
        f'<visual><origin xyz="0 0 {-leg.l2:.6g}"/><geometry><sphere radius='
        f'"{params.foot_radius}"/></geometry><material name="foot"/></visual>'
        f'<collision><origin xyz="0 0 {-leg.l2:.6g}"/><geometry><sphere radius='
        f'"{params.foot_radius}"/></geometry></collision>'
    )
    for name in LEG_NAMES:
        hip, upper, lower = f"{name}_hip", f"{name}_upper", f"{name}_lower"
        crank, coupler = f"{name}_crank", f"{name}_coupler"
        parts.append(
            _joint(f"{name}_abd", "base", hip, hip_position(params, name), (1, 0, 0),
                   *lim["abd"], tau, vel)
        )
        parts.append(
            f"<link name={quoteattr(hip)}>"
            + _box_inertial(m.hip, *hip_box, hip_com, rotor_x=params.rotor_inertia)
            + f'<visual><origin xyz="{_fmt(*hip_com)}"/><geometry><box size="{_fmt(*hip_box)}"/>'
            '</geometry><material name="motor"/></visual></link>'
        )
        parts.append(
            _joint(f"{name}_motor1", hip, upper, (0, 0, -leg.motor_drop), (0, -1, 0),
                   *lim["motor1"], tau, vel)
        )
        parts.append(_rod(upper, m.upper, leg.l1, "link", rotor=params.rotor_inertia))
        parts.append(
            _joint(f"{name}_knee", upper, lower, (0, 0, -leg.l1), (0, -1, 0), *lim["knee"], 0, vel)
        )
        parts.append(_rod(lower, m.lower, leg.l2, "link", foot))
        parts.append(
            _joint(f"{name}_motor2", hip, crank, (leg.motor_spacing, 0, -leg.motor_drop),
                   (0, -1, 0), *lim["motor2"], tau, vel)
        )
        parts.append(_rod(crank, m.crank, leg.l4, "motor", rotor=params.rotor_inertia))
        parts.append(
            _joint(f"{name}_coupler", crank, coupler, (0, 0, -leg.l4), (0, -1, 0),
                   *lim["coupler"], 0, vel)
        )
        parts.append(_rod(coupler, m.coupler, leg.l5, "link"))
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def write_urdf(path: str | Path | None = None, params: Stoch2Params = DEFAULT_PARAMS) -> Path:
    """Write the URDF to ``path`` (a temporary file by default) and return the path."""
    if path is None:
        fd, name = tempfile.mkstemp(prefix="stoch2_", suffix=".urdf")
        path = Path(name)
        with open(fd, "w", encoding="utf-8") as fh:
            fh.write(generate_urdf(params))
        return path
    path = Path(path)
    path.write_text(generate_urdf(params), encoding="utf-8")
    return path
