"""``UdpBackend``: the server's end of the hardware bridge, a :class:`Backend` over UDP.

Per control tick the loop calls ``send_joint_targets(q)`` (or ``send_velocity(v, r)`` in
velocity mode) and then ``step()``. Neither blocks: ``step()`` sends one command packet on a
non-blocking socket (joint mode every tick, 200 Hz; velocity mode every 4th tick, 50 Hz),
reads every datagram already waiting, and returns the newest valid state. ``link_status()``
says whether the link is up (a valid state within ``lost_after_s``, and the robot does not
report its own watchdog) and gives the link statistics.

Its own safety rule, below the loop's gate: while no valid state has arrived for
``lost_after_s``, every command it sends is "stand" (``CMD_STAND``, standing targets or a
zero velocity), whatever the loop passes in. Re-arming after the link returns (a fresh
deadman press) is the loop's gate.

Example::

    >>> robot = UdpBackend("127.0.0.1", 9870)            # a fake-robot listening there
    >>> state = robot.reset()
    >>> robot.send_joint_targets(state.joint_pos)
    >>> state = robot.step(); robot.link_status()["ok"]
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections import deque

import numpy as np

from quadteleop.bridge.interface import RobotState
from quadteleop.bridge.link import Receiver, now_us, open_socket, recv_one
from quadteleop.bridge.protocol import (
    CMD_STAND,
    KIND_STATE,
    ST_FELL,
    ST_TRUTH,
    ST_WATCHDOG,
    JointCommand,
    StatePacket,
    VelocityCommand,
    encode,
    status_names,
)

CONTROL_DT = 0.005  # s, the loop's tick
VELOCITY_EVERY = 4  # ticks between velocity-mode commands (50 Hz)
KP, KD = 60.0, 1.0  # default PD gains sent in joint mode (those of the simulator)
MODES = ("joint", "velocity")
#: datagrams read per step at most: bounds the time of one step under a flood
MAX_READS = 256
_STATS_EVERY_US = 200_000


def standing_targets() -> np.ndarray:
    """The 12 standing joint targets (rad): every foot under its hip on the stance line."""
    from quadteleop.gait.trajectory import STANCE_U
    from quadteleop.robot.kinematics import FiveBarKinematics, leg_ik_3d
    from quadteleop.robot.params import DEFAULT_PARAMS, LEG_NAMES

    abd, sol = leg_ik_3d((0.0, 0.0, STANCE_U), FiveBarKinematics(DEFAULT_PARAMS.leg),
                         DEFAULT_PARAMS)
    return np.array([abd, sol.motor1, sol.motor2] * len(LEG_NAMES))


def quat_to_rpy(q) -> np.ndarray:
    """(x, y, z, w) → roll, pitch, yaw (rad), the convention of pybullet's getEuler."""
    x, y, z, w = (float(c) for c in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def quat_rotate(q, v) -> np.ndarray:
    """Rotate ``v`` by the unit quaternion (x, y, z, w): body → world (plain floats: this
    runs every tick, where numpy's per-call overhead on 3-vectors dominates)."""
    x, y, z, w = (float(c) for c in q)
    vx, vy, vz = (float(c) for c in v)
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return np.array([vx + w * tx + (y * tz - z * ty),
                     vy + w * ty + (z * tx - x * tz),
                     vz + w * tz + (x * ty - y * tx)])


def state_to_robot_state(p: StatePacket, t: float, dt: float = CONTROL_DT) -> RobotState:
    """A state packet as the loop's :class:`RobotState`. Without the sim-truth block the
    base position and linear velocity are zeros (a real robot knows no world position)."""
    x, y, z, w = p.quat
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    quat = (x / norm, y / norm, z / norm, w / norm) if norm > 1e-6 else (0.0, 0.0, 0.0, 1.0)
    qd = np.array(p.joint_vel)
    tau = np.array(p.joint_torque)
    truth = bool(p.status & ST_TRUTH)
    zeros = (0.0, 0.0, 0.0)
    return RobotState(
        t=t,
        base_pos=np.array(p.truth_pos if truth else zeros),
        base_quat=np.array(quat),
        base_rpy=quat_to_rpy(quat),
        base_lin_vel=np.array(p.truth_lin_vel if truth else zeros),
        base_ang_vel=quat_rotate(quat, p.gyro),
        joint_pos=np.array(p.joint_pos),
        joint_vel=qd,
        joint_torque=tau,
        foot_contacts=np.array([bool(p.contacts >> i & 1) for i in range(4)]),
        energy=float(sum(abs(a * b) for a, b in zip(p.joint_vel, p.joint_torque)) * dt),
        fell=bool(p.status & ST_FELL),
    )


def _pct(sorted_vals: list[float], q: float) -> float:
    return sorted_vals[min(len(sorted_vals) - 1, int(q * len(sorted_vals)))]


class UdpBackend:
    """The hardware bridge's server end (see the module docstring)."""

    def __init__(self, host: str, port: int, mode: str = "joint", kp: float = KP,
                 kd: float = KD, lost_after_s: float = 0.1, bind: tuple[str, int] | None = None,
                 session: int | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown bridge mode {mode!r}: joint or velocity")
        if not (0 < port < 65536):
            raise ValueError(f"port must be within 1..65535, got {port}")
        if not (kp >= 0 and kd >= 0):
            raise ValueError("kp and kd must be non-negative")
        try:
            info = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise ValueError(f"cannot resolve robot host {host!r}: {exc}") from None
        self.peer: tuple[str, int] = info[0][4][:2]
        self.mode = mode
        self.kp, self.kd = float(kp), float(kd)
        self.control_dt = CONTROL_DT
        self.lost_after_us = int(lost_after_s * 1e6)
        loopback = self.peer[0].startswith("127.")
        self.sock = open_socket(bind or (("127.0.0.1" if loopback else "0.0.0.0"), 0))
        self.local_address: tuple[str, int] = self.sock.getsockname()
        self.rx = Receiver((KIND_STATE,))
        self.rx.peer = self.peer
        self.session = session if session is not None else int.from_bytes(os.urandom(4), "little")
        self.seq = 0
        self.tx = 0
        self.send_errors = 0
        self.held_ticks = 0  # commands sent as "stand" (after reset, or while the link is down)
        self.reset_gen = 0
        self._stand = True
        self._tick = 0
        self._stand_q = standing_targets()
        #: the 12 standing joint targets (rad)
        self.standing_q = self._stand_q.copy()
        self._q = self._stand_q.copy()
        self._vr = (0.0, 0.0)
        self.newest: StatePacket | None = None
        self._state: RobotState | None = None
        self._t0_us: int | None = None
        self._rtt: deque[float] = deque(maxlen=256)  # network RTT (s), robot hold removed
        self._c2s: deque[float] = deque(maxlen=256)  # command sent → its first state (s)
        self._last_echo = -1
        self._stats: dict = {}
        self._stats_us = 0
        self._opened = time.monotonic()

    # -- Backend -------------------------------------------------------------------------
    def reset(self) -> RobotState:
        """Ask the robot to stand (a new reset generation and the stand flag, held until the
        next target); returns the newest state, or a standing placeholder if none yet."""
        self.reset_gen = (self.reset_gen + 1) & 0xFFFF
        self._stand = True
        self._q = self._stand_q.copy()
        self._vr = (0.0, 0.0)
        self._t0_us = None
        self._state = None
        self._send()
        self._drain()
        return self.read_state()

    def send_joint_targets(self, q: np.ndarray) -> None:
        """Set the 12 joint targets (rad) sent in joint mode; clears the stand flag."""
        q = np.asarray(q, dtype=float)
        if q.shape != (12,):
            raise ValueError(f"need 12 joint targets, got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("joint targets must be finite")
        self._q = q.copy()
        self._stand = False

    def send_velocity(self, v: float, r: float) -> None:
        """Set the (filtered, normalised) command sent in velocity mode; clears the stand flag."""
        v, r = float(v), float(r)
        if not (np.isfinite(v) and np.isfinite(r) and abs(v) <= 1.0 and abs(r) <= 1.0):
            raise ValueError(f"velocity command must be finite and within [-1, 1]: {v}, {r}")
        self._vr = (v, r)
        self._stand = False

    def step(self) -> RobotState:
        """Read what has arrived, send this tick's command (if due; "stand" while the link is
        down) and return the newest valid state. Never blocks."""
        self._drain()
        if self.mode == "joint" or self._tick % VELOCITY_EVERY == 0:
            self._send()
        self._tick += 1
        return self.read_state()

    def read_state(self) -> RobotState:
        if self._state is None:
            if self.newest is None:
                return self._placeholder()
            if self._t0_us is None:
                self._t0_us = self.newest.robot_t_us
            t = (self.newest.robot_t_us - self._t0_us) / 1e6
            self._state = state_to_robot_state(self.newest, t, self.control_dt)
        return self._state

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass

    def __enter__(self) -> UdpBackend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the link ------------------------------------------------------------------------
    def _fresh(self, now: int) -> bool:
        age = self.rx.age_us(now)
        return age is not None and age <= self.lost_after_us

    def _send(self) -> None:
        t = now_us()
        # the bridge's own safety rule: no motion while the link is down, whatever the loop asks
        stand = self._stand or not self._fresh(t)
        self.held_ticks += stand
        flags = CMD_STAND if stand else 0
        if self.mode == "joint":
            q = self._stand_q if stand else self._q
            pkt = JointCommand(self.session, self.seq, t, tuple(q.tolist()), self.kp, self.kd,
                               self.reset_gen, flags)
        else:
            v, r = (0.0, 0.0) if stand else self._vr
            pkt = VelocityCommand(self.session, self.seq, t, v, r, self.reset_gen, flags)
        data = encode(pkt)
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        try:
            self.sock.sendto(data, self.peer)
            self.tx += 1
        except OSError:  # buffer full, network down: the link statistics will show it
            self.send_errors += 1

    def _drain(self) -> None:
        for _ in range(MAX_READS):
            got = recv_one(self.sock)
            if got is None:
                return
            data, addr, recv_us, cut = got
            p = self.rx.feed(data, addr, recv_us, cut)
            if p is None:
                continue
            self.newest = p
            self._state = None
            if p.echo_seq != self._last_echo and p.echo_t_us:
                self._last_echo = p.echo_seq
                c2s = (recv_us - p.echo_t_us) / 1e6
                if 0.0 <= c2s < 10.0:
                    self._c2s.append(c2s)
                    self._rtt.append(max(0.0, c2s - p.hold_us / 1e6))

    def _placeholder(self) -> RobotState:
        from quadteleop.gait.trajectory import STANCE_U
        from quadteleop.robot.params import DEFAULT_PARAMS

        z = -STANCE_U + DEFAULT_PARAMS.foot_radius
        return RobotState(
            t=0.0, base_pos=np.array([0.0, 0.0, z]), base_quat=np.array([0.0, 0.0, 0.0, 1.0]),
            base_rpy=np.zeros(3), base_lin_vel=np.zeros(3), base_ang_vel=np.zeros(3),
            joint_pos=self._stand_q.copy(), joint_vel=np.zeros(12), joint_torque=np.zeros(12),
            foot_contacts=np.ones(4, dtype=bool), energy=0.0, fell=False,
        )

    def link_status(self) -> dict:
        """``ok``, ``reason`` and the link statistics (cheap: no I/O; percentiles are
        recomputed at most every 0.2 s). Times in ms, loss as a fraction."""
        now = now_us()
        age = self.rx.age_us(now)
        p = self.newest
        if age is None:
            ok, reason = False, "no state from the robot yet"
        elif age > self.lost_after_us:
            ok, reason = False, f"no valid state from the robot for {age / 1000:.0f} ms"
        elif p is not None and p.status & ST_WATCHDOG:
            ok, reason = False, "the robot's watchdog holds it: commands do not arrive"
        else:
            ok, reason = True, None
        if now - self._stats_us >= _STATS_EVERY_US or not self._stats:
            self._stats_us = now
            self._stats = self._statistics()
        return {"ok": ok, "reason": reason,
                "state_age_ms": None if age is None else age / 1000.0, **self._stats,
                "robot": status_names(p.status) if p is not None else None}

    def _statistics(self) -> dict:
        rtt = sorted(self._rtt)
        c2s = sorted(self._c2s)
        p = self.newest
        up = None
        if p is not None and p.cmd_rx + p.cmd_gaps > 0:
            up = p.cmd_gaps / (p.cmd_rx + p.cmd_gaps)
        return {
            "mode": self.mode,
            "peer": f"{self.peer[0]}:{self.peer[1]}",
            "loss": self.rx.loss(),
            "uplink_loss": up,
            "rtt_ms": 1000 * _pct(rtt, 0.5) if rtt else None,
            "rtt_p99_ms": 1000 * _pct(rtt, 0.99) if rtt else None,
            "cmd_to_state_ms": 1000 * _pct(c2s, 0.5) if c2s else None,
            "jitter_ms": self.rx.jitter_us / 1000.0,
            "rx": self.rx.rx,
            "accepted": self.rx.accepted,
            "tx": self.tx,
            "send_errors": self.send_errors,
            "dropped": dict(self.rx.dropped),
        }
