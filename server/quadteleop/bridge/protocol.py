"""The bridge's wire format: fixed little-endian binary packets over UDP, CRC32 at the end.

Every packet is ``header | payload | crc32``::

    header  <4sBBHIIQ  24 bytes  magic b"QTLB", version, kind, flags, session, seq, t_us
    payload            depends on kind (JOINT 60 B, VELOCITY 12 B, STATE 248 B)
    crc32   <I          4 bytes  zlib.crc32 of header and payload

* ``session``: a random 32-bit id chosen by the sender at start; its ``seq`` counts from 0.
* ``t_us``: the sender's wall clock (``time.time_ns() // 1000``, µs). Only differences of
  one clock are used (the state echoes the command's ``t_us``), so the clocks need no sync.

Kinds::

    JOINT    <H2x12fff   reset_gen, 12 joint targets (rad, MOTOR_JOINTS order), kp, kd
    VELOCITY <H2xff      reset_gen, v̂, r̂ (normalised, filtered)
    STATE    see STATE_PAYLOAD: echoed command seq/t_us, the robot's hold time, robot time,
             status flags, command counters, joints, IMU, foot contacts, sim-truth block

``decode`` raises :class:`PacketError` with a ``kind`` (one of ``DECODE_ERRORS``) for
anything malformed; it never raises anything else. ``docs/bridge.md`` has the layouts with
example bytes.

Example::

    >>> pkt = VelocityCommand(session=7, seq=0, t_us=1, v=0.5, r=0.0)
    >>> decode(encode(pkt)) == pkt
    True
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field

MAGIC = b"QTLB"
VERSION = 1

KIND_JOINT = 1
KIND_VELOCITY = 2
KIND_STATE = 3

#: command flag: hold the standing pose (set by ``UdpBackend.reset`` until the next target)
CMD_STAND = 0x0001

#: state status flags
ST_WATCHDOG = 0x0001  # no valid command for the watchdog period: holding, damped
ST_STANDING = 0x0002  # holding the standing pose (watchdog, stand request or never commanded)
ST_FELL = 0x0004  # the robot's own fall detector fired
ST_TRUTH = 0x0008  # the sim-truth block is filled (fake robot only)
ST_VELOCITY = 0x0010  # the robot runs in velocity mode (its own gait controller)

STATUS_NAMES = {ST_WATCHDOG: "watchdog", ST_STANDING: "standing", ST_FELL: "fell",
                ST_TRUTH: "truth", ST_VELOCITY: "velocity"}

HEADER = struct.Struct("<4sBBHIIQ")
CRC = struct.Struct("<I")
JOINT_PAYLOAD = struct.Struct("<H2x12fff")
VELOCITY_PAYLOAD = struct.Struct("<H2xff")
#: echo_seq, echo_t_us, hold_us, robot_t_us, status, cmd_rx, cmd_gaps, reset_gen, contacts,
#: then 12 pos, 12 vel, 12 torque, quat xyzw, gyro (body, rad/s), accel (body, m/s²),
#: truth: base position (world, m), base linear velocity (world, m/s)
STATE_PAYLOAD = struct.Struct("<IQIQIIIHBx12f12f12f4f3f3f3f3f")

PAYLOADS = {KIND_JOINT: JOINT_PAYLOAD, KIND_VELOCITY: VELOCITY_PAYLOAD, KIND_STATE: STATE_PAYLOAD}
SIZES = {k: HEADER.size + p.size + CRC.size for k, p in PAYLOADS.items()}
MAX_SIZE = max(SIZES.values())

#: why ``decode`` refuses a packet
DECODE_ERRORS = ("truncated", "oversize", "bad_magic", "version", "kind", "crc", "invalid")

N_JOINTS = 12
U32 = 0xFFFFFFFF


class PacketError(ValueError):
    """A packet that is not a valid bridge packet; ``kind`` says why (``DECODE_ERRORS``)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(f"{kind}: {message}")
        self.kind = kind


@dataclass
class JointCommand:
    """Joint mode: 12 targets (rad), PD gains kp (N m/rad) and kd (N m s/rad)."""

    session: int
    seq: int
    t_us: int
    q: tuple[float, ...]
    kp: float
    kd: float
    reset_gen: int = 0
    flags: int = 0
    kind: int = field(default=KIND_JOINT, init=False)


@dataclass
class VelocityCommand:
    """Velocity mode: the filtered normalised command (v̂, r̂), each in [-1, 1]."""

    session: int
    seq: int
    t_us: int
    v: float
    r: float
    reset_gen: int = 0
    flags: int = 0
    kind: int = field(default=KIND_VELOCITY, init=False)


@dataclass
class StatePacket:
    """What the robot sends back each of its ticks. SI units; body frame for the IMU."""

    session: int
    seq: int
    t_us: int
    echo_seq: int  # seq of the newest valid command the robot holds
    echo_t_us: int  # that command's t_us (the server's clock)
    hold_us: int  # µs between the command's arrival at the robot and this packet's send
    robot_t_us: int  # the robot's clock (µs since it started)
    status: int  # ST_* flags
    cmd_rx: int  # valid commands received so far
    cmd_gaps: int  # command seqs never received (skipped in the accepted sequence)
    reset_gen: int  # the newest reset generation the robot applied
    contacts: int  # bit i: foot i (LEG_NAMES order) touches the ground
    joint_pos: tuple[float, ...]  # (12,) rad
    joint_vel: tuple[float, ...]  # (12,) rad/s
    joint_torque: tuple[float, ...]  # (12,) N m
    quat: tuple[float, ...]  # (4,) x, y, z, w: body to world
    gyro: tuple[float, ...]  # (3,) rad/s, body frame
    accel: tuple[float, ...]  # (3,) m/s², body frame, specific force (1 g up at rest)
    truth_pos: tuple[float, ...] = (0.0, 0.0, 0.0)  # (3,) m, world; valid if ST_TRUTH
    truth_lin_vel: tuple[float, ...] = (0.0, 0.0, 0.0)  # (3,) m/s, world; valid if ST_TRUTH
    flags: int = 0
    kind: int = field(default=KIND_STATE, init=False)


Packet = JointCommand | VelocityCommand | StatePacket


def _finite(values) -> bool:
    return all(math.isfinite(x) for x in values)


def _check_header(p: Packet) -> None:
    if not (0 <= p.session <= U32 and 0 <= p.seq <= U32 and 0 <= p.t_us < 2**64):
        raise PacketError("invalid", "session, seq or t_us out of range")


def encode(p: Packet) -> bytes:
    """Serialise a packet (appends the CRC). Raises :class:`PacketError` ('invalid') for
    values that do not fit or are not finite."""
    _check_header(p)
    try:
        if isinstance(p, JointCommand):
            if len(p.q) != N_JOINTS or not _finite((*p.q, p.kp, p.kd)):
                raise PacketError("invalid", "need 12 finite joint targets and finite gains")
            body = JOINT_PAYLOAD.pack(p.reset_gen, *p.q, p.kp, p.kd)
        elif isinstance(p, VelocityCommand):
            if not _finite((p.v, p.r)):
                raise PacketError("invalid", "v and r must be finite")
            body = VELOCITY_PAYLOAD.pack(p.reset_gen, p.v, p.r)
        elif isinstance(p, StatePacket):
            floats = (*p.joint_pos, *p.joint_vel, *p.joint_torque, *p.quat, *p.gyro, *p.accel,
                      *p.truth_pos, *p.truth_lin_vel)
            if len(floats) != 3 * N_JOINTS + 16:
                raise PacketError("invalid", "state arrays have the wrong lengths")
            body = STATE_PAYLOAD.pack(p.echo_seq, p.echo_t_us, p.hold_us, p.robot_t_us,
                                      p.status, p.cmd_rx, p.cmd_gaps, p.reset_gen, p.contacts,
                                      *floats)
        else:
            raise PacketError("kind", f"not a packet: {type(p).__name__}")
    except (struct.error, OverflowError) as exc:
        raise PacketError("invalid", str(exc)) from None
    head = HEADER.pack(MAGIC, VERSION, p.kind, p.flags, p.session, p.seq, p.t_us)
    data = head + body
    return data + CRC.pack(zlib.crc32(data))


def decode(data: bytes | bytearray | memoryview) -> Packet:
    """Parse and check one packet. Raises :class:`PacketError` for anything malformed:
    short (``truncated``), long (``oversize``), wrong magic, version or kind, CRC mismatch,
    or numbers that are not finite or out of range (``invalid``: negative gains, |v̂| or
    |r̂| above 1)."""
    data = bytes(data)
    n = len(data)
    if n < HEADER.size + CRC.size:
        raise PacketError("truncated", f"{n} bytes is shorter than a header")
    magic, version, kind, flags, session, seq, t_us = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PacketError("bad_magic", f"magic {magic!r}")
    if version != VERSION:
        raise PacketError("version", f"protocol version {version}, this end speaks {VERSION}")
    size = SIZES.get(kind)
    if size is None:
        raise PacketError("kind", f"unknown packet kind {kind}")
    if n < size:
        raise PacketError("truncated", f"{n} bytes, kind {kind} needs {size}")
    if n > size:
        raise PacketError("oversize", f"{n} bytes, kind {kind} has {size}")
    (crc,) = CRC.unpack_from(data, size - CRC.size)
    if zlib.crc32(data[: size - CRC.size]) != crc:
        raise PacketError("crc", "CRC32 mismatch")
    vals = PAYLOADS[kind].unpack_from(data, HEADER.size)
    if not _finite(v for v in vals if isinstance(v, float)):
        raise PacketError("invalid", "non-finite number in the payload")
    head = dict(session=session, seq=seq, t_us=t_us, flags=flags)
    if kind == KIND_JOINT:
        if vals[13] < 0.0 or vals[14] < 0.0:
            raise PacketError("invalid", "negative PD gain")
        return JointCommand(**head, reset_gen=vals[0], q=vals[1:13], kp=vals[13], kd=vals[14])
    if kind == KIND_VELOCITY:
        if abs(vals[1]) > 1.0 or abs(vals[2]) > 1.0:
            raise PacketError("invalid", "v and r must be within [-1, 1]")
        return VelocityCommand(**head, reset_gen=vals[0], v=vals[1], r=vals[2])
    f = vals[9:]
    return StatePacket(
        **head, echo_seq=vals[0], echo_t_us=vals[1], hold_us=vals[2], robot_t_us=vals[3],
        status=vals[4], cmd_rx=vals[5], cmd_gaps=vals[6], reset_gen=vals[7], contacts=vals[8],
        joint_pos=f[0:12], joint_vel=f[12:24], joint_torque=f[24:36], quat=f[36:40],
        gyro=f[40:43], accel=f[43:46], truth_pos=f[46:49], truth_lin_vel=f[49:52],
    )


def status_names(status: int) -> list[str]:
    """The names of the set ``ST_*`` flags, e.g. ``["watchdog", "standing"]``."""
    return [name for bit, name in STATUS_NAMES.items() if status & bit]
