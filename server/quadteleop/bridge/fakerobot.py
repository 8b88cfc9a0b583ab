"""The fake robot: the pybullet Stoch 2 behind the bridge protocol, as the robot's computer.

It runs in real time at 200 Hz on absolute deadlines. Between ticks it waits on its socket,
so packets are read (and impaired packets released) when they are due, not once per tick.
Each tick it:

1. takes the newest valid command (every datagram goes through :class:`link.Receiver`:
   malformed, late, duplicate, out-of-order or foreign-session packets are dropped and
   counted; nothing a datagram holds can raise out of the loop);
2. applies its **watchdog**: from the first tick at least ``WATCHDOG_S - 1 tick`` after the
   newest valid command (so the hold starts within 100 ms), or before any command, it holds
   the standing pose with damping (``HOLD_KP``, ``HOLD_KD``), sets ``ST_WATCHDOG`` and
   resets its gait controller, whatever the server does;
3. otherwise follows the command: joint mode sets the 12 targets and the (clamped) gains;
   velocity mode runs its own ``GaitController`` on the received (v̂, r̂) (the server sends
   the filtered command; the filter does not run on board here). The ``CMD_STAND`` flag holds
   the standing pose; a new ``reset_gen`` (or a new server session) re-places the simulated
   robot standing at the origin (a real robot would stand up where it is);
4. steps the simulator one control period and sends a state packet to the sender of the
   newest valid command, through the outbound impairment.

Impairments (loss, delay ± jitter) apply to both directions, to make a bad Wi-Fi link on
loopback. On SIGTERM/SIGINT (or after ``seconds``) it returns its counts.
"""

from __future__ import annotations

import math
import os
import select
import time

import numpy as np

from quadteleop.bridge.link import Impairment, Receiver, now_us, open_socket, recv_one
from quadteleop.bridge.protocol import (
    CMD_STAND,
    KIND_JOINT,
    KIND_VELOCITY,
    ST_FELL,
    ST_STANDING,
    ST_TRUTH,
    ST_VELOCITY,
    ST_WATCHDOG,
    StatePacket,
    encode,
)
from quadteleop.bridge.udp import quat_rotate

WATCHDOG_S = 0.1  # s without a valid command before the hold
#: Standing hold: a softer kp at the same kd, so relatively more damped than walking (60, 1).
#: A higher kd is not damping in this simulator: the PD torque is recomputed every 1/600 s
#: physics step, and kd >= 1.5 N m s/rad makes the light five-bar links chatter, which
#: creeps the standing robot forward at 0.42 m/s (measured with kp 40-100 after a trot).
HOLD_KP, HOLD_KD = 40.0, 1.0
#: the gains a command may ask for are clamped to these (the simulator's stable range)
KP_MAX, KD_MAX = 100.0, 1.2
MAX_READS = 512  # datagrams read per wake-up at most (the tick is never starved)
GRAVITY = np.array([0.0, 0.0, 9.81])


class FakeRobot:
    """One simulated robot listening on ``listen``; ``run()`` until stopped."""

    def __init__(self, listen: tuple[str, int] = ("127.0.0.1", 0), mode: str = "joint",
                 loss: float = 0.0, delay_ms: float = 0.0, jitter_ms: float = 0.0,
                 seed: int | None = None, gait: str = "learned") -> None:
        if mode not in ("joint", "velocity"):
            raise ValueError(f"unknown mode {mode!r}: joint or velocity")
        from quadteleop.sim.backend import CONTROL_DT, PybulletBackend

        self.mode = mode
        self.inbound = Impairment(loss, delay_ms / 1000, jitter_ms / 1000, seed)
        self.outbound = Impairment(loss, delay_ms / 1000, jitter_ms / 1000,
                                   None if seed is None else seed + 1)
        self.rx = Receiver((KIND_JOINT,) if mode == "joint" else (KIND_VELOCITY,),
                           session_timeout_s=WATCHDOG_S)
        try:
            self.sock = open_socket(listen)
        except OSError as exc:
            raise ValueError(f"cannot listen on {listen[0]}:{listen[1]}: {exc}") from None
        self.address: tuple[str, int] = self.sock.getsockname()
        self.sim = PybulletBackend()
        self.dt = CONTROL_DT
        self.ctl = None
        if mode == "velocity":
            from quadteleop.gait.controller import GaitController

            self.ctl = GaitController(gait)
        self.stand_q = self.sim._stand_targets.copy()
        self.walk_gains = (self.sim.kp, self.sim.kd)
        self.session = int.from_bytes(os.urandom(4), "little")
        self.seq = 0
        self.cmd = None  # newest valid command
        self.cmd_arrival_us = 0
        self.reply_to: tuple | None = None
        self.applied_gen: tuple[int, int] | None = None  # (session, reset_gen) applied
        self.counts = {"ticks": 0, "overruns": 0, "tx": 0, "send_errors": 0,
                       "watchdog_engaged": 0, "resets": 0}
        self._watchdog = True
        self._stop = False
        self._t_start = time.monotonic()
        self.state = self.sim.reset()
        self._prev_vel = self.state.base_lin_vel.copy()

    def stop(self) -> None:
        """Ask ``run`` to return after the current wake-up (safe from a signal handler)."""
        self._stop = True

    # -- the loop ------------------------------------------------------------------------
    def run(self, seconds: float | None = None) -> dict:
        """Tick at 200 Hz until ``stop()`` (or ``seconds`` of wall time); returns counts."""
        t_end = None if seconds is None else time.monotonic() + seconds
        next_tick = time.monotonic()
        while not self._stop and (t_end is None or time.monotonic() < t_end):
            now = time.monotonic()
            wake = min(x for x in (next_tick, self.inbound.next_due(),
                                   self.outbound.next_due()) if x is not None)
            if wake > now:
                select.select([self.sock], [], [], wake - now)
            self._read(time.monotonic())
            now = time.monotonic()
            for data, addr in self.outbound.pop_due(now):
                self._sendto(data, addr)
            if now >= next_tick:
                self._tick()
                next_tick += self.dt
                if time.monotonic() - next_tick > 0.1:  # far behind: skip, do not burst
                    self.counts["overruns"] += 1
                    next_tick = time.monotonic() + self.dt
        return self.report()

    def _read(self, now: float) -> None:
        for _ in range(MAX_READS):
            got = recv_one(self.sock)
            if got is None:
                break
            if self.inbound.active:
                self.inbound.push(now, got)
            else:
                self._accept(*got)
        for data, addr, _, cut in self.inbound.pop_due(now):
            self._accept(data, addr, now_us(), cut)  # arrives now, after its delay

    def _accept(self, data: bytes, addr: tuple, recv_us: int, cut: bool) -> None:
        p = self.rx.feed(data, addr, recv_us, cut)
        if p is not None:
            self.cmd, self.cmd_arrival_us, self.reply_to = p, recv_us, addr

    def _tick(self) -> None:
        sim, cmd = self.sim, self.cmd
        now = now_us()
        age = None if cmd is None else now - self.cmd_arrival_us
        watchdog = age is None or age >= (WATCHDOG_S - self.dt) * 1e6
        if watchdog and not self._watchdog:
            self.counts["watchdog_engaged"] += 1
        self._watchdog = watchdog
        standing = True
        if watchdog:
            q, gains = self.stand_q, (HOLD_KP, HOLD_KD)
            if self.ctl is not None:
                self.ctl.reset()
        else:
            if (cmd.session, cmd.reset_gen) != self.applied_gen:
                self.applied_gen = (cmd.session, cmd.reset_gen)
                self.counts["resets"] += 1
                self.state = sim.reset()
                self._prev_vel = self.state.base_lin_vel.copy()
                if self.ctl is not None:
                    self.ctl.reset()
            if cmd.flags & CMD_STAND:
                q, gains = self.stand_q, self.walk_gains
            elif cmd.kind == KIND_JOINT:
                q = np.asarray(cmd.q)
                gains = (min(cmd.kp, KP_MAX), min(cmd.kd, KD_MAX))
                standing = False
            else:
                q, gains = self.ctl.step(cmd.v, cmd.r), self.walk_gains
                standing = not self.ctl.walking
        sim.kp, sim.kd = gains
        sim.send_joint_targets(q)
        self.state = sim.step()
        self.counts["ticks"] += 1
        if self.reply_to is not None:
            self._send_state(watchdog, standing)

    def _send_state(self, watchdog: bool, standing: bool) -> None:
        s, cmd = self.state, self.cmd
        inv = np.array([-s.base_quat[0], -s.base_quat[1], -s.base_quat[2], s.base_quat[3]])
        accel_world = (s.base_lin_vel - self._prev_vel) / self.dt + GRAVITY
        self._prev_vel = s.base_lin_vel.copy()
        status = ST_TRUTH | (ST_WATCHDOG if watchdog else 0) | (ST_STANDING if standing else 0)
        status |= (ST_FELL if s.fell else 0) | (ST_VELOCITY if self.mode == "velocity" else 0)
        t = now_us()
        contacts = sum(1 << i for i, c in enumerate(s.foot_contacts) if c)
        pkt = StatePacket(
            session=self.session, seq=self.seq, t_us=t, echo_seq=cmd.seq, echo_t_us=cmd.t_us,
            hold_us=max(0, min(t - self.cmd_arrival_us, 0xFFFFFFFF)),
            robot_t_us=int((time.monotonic() - self._t_start) * 1e6), status=status,
            cmd_rx=self.rx.accepted & 0xFFFFFFFF, cmd_gaps=self.rx.gaps & 0xFFFFFFFF,
            reset_gen=self.applied_gen[1] if self.applied_gen else 0, contacts=contacts,
            joint_pos=tuple(s.joint_pos), joint_vel=tuple(s.joint_vel),
            joint_torque=tuple(s.joint_torque), quat=tuple(s.base_quat),
            gyro=tuple(quat_rotate(inv, s.base_ang_vel)),
            accel=tuple(quat_rotate(inv, accel_world)),
            truth_pos=tuple(s.base_pos), truth_lin_vel=tuple(s.base_lin_vel),
        )
        if not all(math.isfinite(x) for x in (*pkt.gyro, *pkt.accel)):
            return  # the physics blew up: send nothing rather than garbage
        data = encode(pkt)
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        if self.outbound.active:
            self.outbound.push(time.monotonic(), (data, self.reply_to))
        else:
            self._sendto(data, self.reply_to)

    def _sendto(self, data: bytes, addr: tuple) -> None:
        try:
            self.sock.sendto(data, addr)
            self.counts["tx"] += 1
        except OSError:
            self.counts["send_errors"] += 1

    def report(self) -> dict:
        """Counts: ticks, what was received, accepted and dropped (by kind), and sent."""
        return {**self.counts, "rx": self.rx.rx, "accepted": self.rx.accepted,
                "dropped": dict(self.rx.dropped), "lost_in": self.inbound.lost,
                "lost_out": self.outbound.lost, "watchdog": self._watchdog}

    def close(self) -> None:
        self.sim.close()
        try:
            self.sock.close()
        except OSError:
            pass
