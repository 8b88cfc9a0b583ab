"""UdpBackend against a scripted peer socket in this process (real UDP on loopback)."""

from __future__ import annotations

import random
import socket
import time

import numpy as np
import pytest

from bridge_fuzz import fuzz_packet
from quadteleop.bridge.link import now_us
from quadteleop.bridge.protocol import (
    CMD_STAND,
    ST_FELL,
    ST_TRUTH,
    ST_WATCHDOG,
    JointCommand,
    PacketError,
    StatePacket,
    VelocityCommand,
    decode,
    encode,
)
from quadteleop.bridge.udp import UdpBackend, standing_targets


class Peer:
    """A robot stand-in: reads commands, answers with state packets it is told to send."""

    def __init__(self, port: int = 0, session: int = 4242) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.session, self.seq = session, 0
        self.addr = None
        self.last: JointCommand | VelocityCommand | None = None

    def commands(self, wait_s: float = 0.0) -> list:
        out, deadline = [], time.monotonic() + wait_s
        while True:
            try:
                data, self.addr = self.sock.recvfrom(2048)
            except BlockingIOError:
                if out or time.monotonic() >= deadline:
                    return out
                time.sleep(0.0005)
                continue
            try:
                self.last = decode(data)
                out.append(self.last)
            except PacketError:
                pass

    def packet(self, seq: int | None = None, status: int = ST_TRUTH, x: float = 1.0,
               quat=(0.0, 0.0, 0.0, 1.0), gyro=(0.0, 0.0, 0.0)) -> StatePacket:
        seq = self.seq if seq is None else seq
        c = self.last
        return StatePacket(
            session=self.session, seq=seq, t_us=now_us(),
            echo_seq=c.seq if c else 0, echo_t_us=c.t_us if c else 0, hold_us=1000,
            robot_t_us=seq * 5000, status=status, cmd_rx=seq, cmd_gaps=0, reset_gen=1,
            contacts=0b0101, joint_pos=tuple(0.01 * i for i in range(12)),
            joint_vel=(1.0,) * 12, joint_torque=(2.0,) * 12, quat=quat, gyro=gyro,
            accel=(0.0, 0.0, 9.81), truth_pos=(x, 0.5, 0.25), truth_lin_vel=(0.3, 0.0, 0.0))

    def send(self, p: StatePacket | bytes, to=None) -> None:
        self.sock.sendto(p if isinstance(p, bytes) else encode(p), to or self.addr)
        if isinstance(p, StatePacket):
            self.seq = max(self.seq, p.seq + 1)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def link():
    peer = Peer()
    backend = UdpBackend("127.0.0.1", peer.port)
    yield peer, backend
    backend.close()
    peer.close()


def settle() -> None:
    time.sleep(0.002)


def test_reset_without_a_robot_is_quick_and_standing(link):
    peer, backend = link
    t0 = time.perf_counter()
    s = backend.reset()
    assert time.perf_counter() - t0 < 0.05
    assert not s.fell and np.allclose(s.joint_pos, standing_targets())
    st = backend.link_status()
    assert st["ok"] is False and "no state" in st["reason"]
    (cmd,) = peer.commands(0.2)
    assert cmd.flags & CMD_STAND and cmd.reset_gen == 1
    assert np.allclose(cmd.q, standing_targets(), atol=1e-6)


def test_joint_commands_carry_targets_and_gains_once_the_link_is_up(link):
    peer, backend = link
    backend.reset()
    peer.commands(0.2)
    peer.send(peer.packet())
    settle()
    q = standing_targets() + 0.05
    backend.send_joint_targets(q)
    backend.step()
    (cmd,) = peer.commands(0.2)
    assert isinstance(cmd, JointCommand) and not cmd.flags & CMD_STAND
    assert np.allclose(cmd.q, q, atol=1e-6) and (cmd.kp, cmd.kd) == (60.0, 1.0)
    st = backend.link_status()
    assert st["ok"] and st["tx"] == 2 and st["rx"] == 1
    with pytest.raises(ValueError):
        backend.send_joint_targets(np.full(12, np.nan))
    with pytest.raises(ValueError):
        backend.send_joint_targets(np.zeros(11))


def test_velocity_mode_sends_at_50_hz():
    peer = Peer()
    backend = UdpBackend("127.0.0.1", peer.port, mode="velocity")
    try:
        backend.reset()
        peer.commands(0.2)
        peer.send(peer.packet())
        settle()
        for _ in range(12):
            backend.send_velocity(0.5, -0.25)
            backend.send_joint_targets(standing_targets())  # what the loop also calls
            backend.step()
        cmds = peer.commands(0.2)
        assert len(cmds) == 3 and all(isinstance(c, VelocityCommand) for c in cmds)
        assert [(c.v, c.r) for c in cmds] == [(0.5, -0.25)] * 3
        with pytest.raises(ValueError):
            backend.send_velocity(1.5, 0.0)
    finally:
        backend.close()
        peer.close()


def test_newest_state_by_seq_conversion_and_rtt(link):
    peer, backend = link
    backend.reset()
    peer.commands(0.2)
    # yaw 90°, spinning at 1 rad/s about the body z axis
    quat = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))
    peer.send(peer.packet(seq=5, x=2.0, quat=quat, gyro=(0.0, 0.0, 1.0)))
    peer.send(peer.packet(seq=3, x=9.0))
    settle()
    s = backend.step()
    assert s.base_pos[0] == pytest.approx(2.0)
    assert s.base_rpy[2] == pytest.approx(np.pi / 2, abs=1e-5)
    assert s.base_ang_vel == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)
    assert list(s.foot_contacts) == [True, False, True, False] and not s.fell
    assert s.energy == pytest.approx(12 * 2.0 * 0.005)
    st = backend.link_status()
    assert st["dropped"]["out_of_order"] == 1 and st["rtt_ms"] is not None
    assert 0 <= st["rtt_ms"] < 50
    # no truth block: no world position; the fall flag comes through
    peer.send(peer.packet(seq=6, status=ST_FELL))
    settle()
    s = backend.step()
    assert s.fell and np.all(s.base_pos == 0.0)


def drive_until(backend, peer, seconds: float, answer: bool, q) -> list[float]:
    """Tick at 200 Hz for ``seconds``, the peer answering each command or not; returns the
    times (s from start) at which link_status said ok."""
    oks, t0 = [], time.perf_counter()
    for k in range(round(seconds / 0.005)):
        backend.send_joint_targets(q)
        backend.step()
        peer.commands()
        if answer:
            peer.send(peer.packet())
        if backend.link_status()["ok"]:
            oks.append(time.perf_counter() - t0)
        time.sleep(max(0.0, t0 + (k + 1) * 0.005 - time.perf_counter()))
    return oks


def test_lost_link_is_reported_and_holds_the_robot(link):
    peer, backend = link
    backend.reset()
    peer.commands(0.2)
    walk = standing_targets() + 0.1
    assert drive_until(backend, peer, 0.3, True, walk)
    assert backend.link_status()["ok"] and not peer.last.flags & CMD_STAND
    t0 = time.perf_counter()
    oks = drive_until(backend, peer, 0.4, False, walk)
    lost_after = max(oks, default=0.0)
    assert lost_after < 0.13, "no valid state for 100 ms must read as a lost link"
    st = backend.link_status()
    assert not st["ok"] and "no valid state" in st["reason"]
    # what went out after the loss: "stand" with standing targets, whatever the loop passed
    backend.send_joint_targets(walk)
    backend.step()
    cmds = peer.commands(0.1)
    assert cmds and all(c.flags & CMD_STAND for c in cmds)
    assert np.allclose(cmds[-1].q, standing_targets(), atol=1e-6)
    assert time.perf_counter() - t0 > 0.3
    # the robot restarts (a new session, seq from 0): the link comes back
    peer.session, peer.seq = 999, 0
    assert drive_until(backend, peer, 0.1, True, walk)
    assert backend.link_status()["ok"] and backend.rx.session == 999


def test_the_robots_watchdog_reads_as_not_ok(link):
    peer, backend = link
    backend.reset()
    peer.commands(0.2)
    peer.send(peer.packet(status=ST_TRUTH | ST_WATCHDOG))
    settle()
    backend.step()
    st = backend.link_status()
    assert not st["ok"] and "watchdog" in st["reason"] and "watchdog" in st["robot"]


def fuzz_backend(peer: Peer, backend: UdpBackend, n: int) -> None:
    """Random, truncated, replayed and bit-flipped datagrams from the robot's address (and
    one in 50 from elsewhere): all counted as dropped, no valid state taken, no exception."""
    backend.reset()
    peer.commands(0.2)
    valid = []
    for _ in range(64):
        valid.append(encode(peer.packet()))
        peer.send(valid[-1])
        peer.seq += 1
        backend.step()
    settle()
    backend.step()
    accepted, rx0 = backend.rx.accepted, backend.rx.rx
    assert accepted == 64
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(15)
    t0 = time.perf_counter()
    try:
        for i in range(n):
            data = fuzz_packet(rng, valid, i, 400, 276)
            (other if i % 50 == 0 else peer.sock).sendto(data, backend.local_address)
            if i % 100 == 99:  # keep within the socket's buffer: the backend reads each tick
                backend.step()
                peer.commands()
        for _ in range(20):
            backend.step()
            settle()
    finally:
        other.close()
    st = backend.link_status()
    assert backend.rx.rx - rx0 == n, "every datagram was read"
    assert backend.rx.accepted == accepted and sum(st["dropped"].values()) == n
    d = st["dropped"]
    assert d["foreign"] == n // 50 and d["duplicate"] > 0 and d["crc"] > 0
    assert d["truncated"] > 0 and d["bad_magic"] > 0
    assert time.perf_counter() - t0 < 60


def test_fuzzing_the_backends_socket(link):
    fuzz_backend(*link, 20_000)


@pytest.mark.slow
@pytest.mark.e2e
def test_fuzzing_the_backends_socket_100k(link):
    fuzz_backend(*link, 100_000)


def test_cli_registers_its_commands():
    import argparse

    from quadteleop.bridge.cli import main, parse_listen, register, register_bench

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    register(sub)
    register_bench(sub.add_parser("bench").add_subparsers(dest="bench"))
    a = parser.parse_args(["fake-robot", "--listen", "127.0.0.1:0", "--loss", "0.05",
                           "--delay", "20", "--jitter", "5", "--mode", "velocity"])
    assert (a.loss, a.delay, a.jitter, a.mode) == (0.05, 20.0, 5.0, "velocity")
    b = parser.parse_args(["bench", "bridge", "--seconds", "3"])
    assert b.seconds == 3.0 and callable(b.handler)
    assert parse_listen("127.0.0.1:9870") == ("127.0.0.1", 9870)
    for bad in ("9870", "host:", ":80", "h:99999", "h:x"):
        with pytest.raises(ValueError):
            parse_listen(bad)
    assert main(["fake-robot", "--listen", "127.0.0.1:0", "--loss", "1.5"]) == 2


def test_quaternion_helpers_match_pybullet():
    import pybullet as pb

    from quadteleop.bridge.udp import quat_rotate, quat_to_rpy

    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        m = np.array(pb.getMatrixFromQuaternion(q)).reshape(3, 3)
        assert quat_rotate(q, v) == pytest.approx(m @ v, abs=1e-9)
        assert quat_to_rpy(q) == pytest.approx(pb.getEulerFromQuaternion(q), abs=1e-9)
