"""The bridge's packets and the receiving checks: layouts, every refusal, link statistics."""

from __future__ import annotations

import math
import random
import struct
import zlib

import pytest

from quadteleop.bridge import make_backend, parse_udp_spec
from quadteleop.bridge.link import DROP_KINDS, Impairment, Receiver
from quadteleop.bridge.protocol import (
    CMD_STAND,
    HEADER,
    KIND_JOINT,
    KIND_STATE,
    KIND_VELOCITY,
    MAGIC,
    SIZES,
    ST_TRUTH,
    ST_WATCHDOG,
    JointCommand,
    PacketError,
    StatePacket,
    VelocityCommand,
    decode,
    encode,
    status_names,
)


def joint(seq: int = 5, session: int = 77, t_us: int = 1_000_000) -> JointCommand:
    return JointCommand(session, seq, t_us, tuple(0.1 * i for i in range(12)), 60.0, 1.0,
                        reset_gen=3, flags=CMD_STAND)


def state(seq: int = 9, session: int = 1234, t_us: int = 2_000_000) -> StatePacket:
    return StatePacket(
        session=session, seq=seq, t_us=t_us, echo_seq=5, echo_t_us=1_000_000, hold_us=2500,
        robot_t_us=123456, status=ST_TRUTH | ST_WATCHDOG, cmd_rx=100, cmd_gaps=3, reset_gen=3,
        contacts=0b1010, joint_pos=tuple(0.5 - 0.1 * i for i in range(12)),
        joint_vel=tuple(float(i) for i in range(12)),
        joint_torque=tuple(-1.0 * i for i in range(12)),
        quat=(0.0, 0.0, 0.0, 1.0), gyro=(0.1, -0.2, 0.3), accel=(0.0, 0.0, 9.81),
        truth_pos=(1.0, 2.0, 0.25), truth_lin_vel=(0.3, 0.0, 0.0))


def _close(a, b) -> bool:
    return all(math.isclose(x, y, rel_tol=1e-6, abs_tol=1e-6) for x, y in zip(a, b))


def test_sizes_and_header_layout():
    assert HEADER.size == 24
    assert SIZES == {KIND_JOINT: 88, KIND_VELOCITY: 40, KIND_STATE: 276}
    data = encode(joint())
    assert len(data) == 88 and data[:4] == MAGIC == b"QTLB"
    magic, version, kind, flags, session, seq, t_us = HEADER.unpack_from(data)
    assert (version, kind, flags, session, seq, t_us) == (1, KIND_JOINT, CMD_STAND, 77, 5, 10**6)
    # CRC32 of everything before it, little-endian
    assert struct.unpack("<I", data[-4:])[0] == zlib.crc32(data[:-4])


def test_round_trips():
    j = decode(encode(joint()))
    assert isinstance(j, JointCommand) and j.seq == 5 and j.reset_gen == 3
    assert _close(j.q, joint().q) and j.kp == 60.0 and j.kd == 1.0 and j.flags == CMD_STAND
    v = decode(encode(VelocityCommand(1, 2, 3, 0.5, -0.25)))
    assert isinstance(v, VelocityCommand) and (v.v, v.r) == (0.5, -0.25)
    s0 = state()
    s = decode(encode(s0))
    assert isinstance(s, StatePacket)
    for name in ("echo_seq", "echo_t_us", "hold_us", "robot_t_us", "status", "cmd_rx",
                 "cmd_gaps", "reset_gen", "contacts", "seq", "session", "t_us"):
        assert getattr(s, name) == getattr(s0, name), name
    for name in ("joint_pos", "joint_vel", "joint_torque", "quat", "gyro", "accel",
                 "truth_pos", "truth_lin_vel"):
        assert _close(getattr(s, name), getattr(s0, name)), name
    assert status_names(s.status) == ["watchdog", "truth"]


def test_every_single_bit_flip_is_refused():
    for data in (encode(joint()), encode(state())):
        for bit in range(8 * len(data)):
            bad = bytearray(data)
            bad[bit // 8] ^= 1 << (bit % 8)
            with pytest.raises(PacketError) as exc:
                decode(bytes(bad))
            assert exc.value.kind in ("crc", "bad_magic", "version", "kind", "truncated",
                                      "oversize")


def test_each_refusal_has_its_kind():
    data = encode(state())
    for n in range(len(data)):
        with pytest.raises(PacketError, match="truncated"):
            decode(data[:n])
    with pytest.raises(PacketError) as exc:
        decode(data + b"\0")
    assert exc.value.kind == "oversize"
    with pytest.raises(PacketError) as exc:
        decode(b"XXXX" + data[4:])
    assert exc.value.kind == "bad_magic"

    def recrc(b: bytes) -> bytes:
        return b[:-4] + struct.pack("<I", zlib.crc32(b[:-4]))

    b = bytearray(data)
    b[4] = 2  # a version this end does not speak, with a good CRC
    with pytest.raises(PacketError) as exc:
        decode(recrc(bytes(b)))
    assert exc.value.kind == "version"
    b = bytearray(data)
    b[5] = 9
    with pytest.raises(PacketError) as exc:
        decode(recrc(bytes(b)))
    assert exc.value.kind == "kind"
    # a NaN target with a correct CRC is still refused
    j = bytearray(encode(joint()))
    struct.pack_into("<f", j, HEADER.size + 4, float("nan"))
    with pytest.raises(PacketError) as exc:
        decode(recrc(bytes(j)))
    assert exc.value.kind == "invalid"
    v = bytearray(encode(VelocityCommand(1, 2, 3, 0.5, 0.0)))
    struct.pack_into("<f", v, HEADER.size + 4, 1.5)  # |v̂| > 1
    with pytest.raises(PacketError, match="invalid"):
        decode(recrc(bytes(v)))


def test_encode_refuses_bad_values():
    with pytest.raises(PacketError, match="invalid"):
        encode(VelocityCommand(1, 2, 3, float("inf"), 0.0))
    with pytest.raises(PacketError, match="invalid"):
        encode(JointCommand(1, 2, 3, (0.0,) * 11, 60.0, 1.0))
    with pytest.raises(PacketError, match="invalid"):
        encode(VelocityCommand(1, 2**32, 3, 0.0, 0.0))
    with pytest.raises(PacketError, match="invalid"):
        encode(JointCommand(1, 2, 3, (1e300,) * 12, 60.0, 1.0))


def test_random_bytes_only_ever_raise_packet_error():
    rng = random.Random(1)
    valid = [encode(joint()), encode(state()), encode(VelocityCommand(1, 2, 3, 0.1, 0.2))]
    for i in range(20000):
        if i % 2:
            data = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 300)))
            if i % 4 == 1:
                data = MAGIC + bytes([1, rng.randrange(1, 4)]) + data  # get past the magic
        else:
            b = bytearray(rng.choice(valid))
            for _ in range(rng.randrange(1, 6)):
                b[rng.randrange(len(b))] = rng.getrandbits(8)
            data = bytes(b[: rng.randrange(len(b) + 1)]) if i % 3 == 0 else bytes(b)
        try:
            decode(data)
        except PacketError as exc:
            assert exc.kind in ("truncated", "oversize", "bad_magic", "version", "kind", "crc",
                                "invalid")
        # a random mutation passing the CRC is a 2^-32 event: still a well-formed packet


def feed(rx: Receiver, p, recv_us: int, addr=("127.0.0.1", 9)):
    return rx.feed(encode(p), addr, recv_us)


def test_receiver_duplicates_out_of_order_and_kinds():
    rx = Receiver((KIND_STATE,))
    assert feed(rx, state(seq=10), 10_000) is not None
    assert feed(rx, state(seq=10), 10_100) is None  # the same again
    assert feed(rx, state(seq=12), 10_200) is not None
    assert feed(rx, state(seq=11), 10_300) is None  # older than the newest: too late to use
    assert feed(rx, state(seq=12), 10_400) is None
    assert rx.feed(encode(joint(seq=99, session=1234)), ("127.0.0.1", 9), 10_500) is None
    assert rx.feed(b"garbage!" * 4, ("127.0.0.1", 9), 10_600) is None
    assert rx.dropped["duplicate"] == 2 and rx.dropped["out_of_order"] == 1
    assert rx.dropped["kind"] == 1 and rx.dropped["bad_magic"] == 1
    assert rx.accepted == 2 and rx.rx == 7
    assert rx.gaps == 0 and rx.loss() == 0.0  # 11 came, only out of order
    assert set(DROP_KINDS) >= {"crc", "truncated", "late", "duplicate", "out_of_order",
                               "bad_magic", "version"}


def test_receiver_sessions_foreign_and_late():
    rx = Receiver((KIND_STATE,), session_timeout_s=0.1, late_s=0.05)
    rx.peer = ("127.0.0.1", 9)
    assert feed(rx, state(seq=0, session=1, t_us=0), 1_000) is not None
    assert feed(rx, state(seq=1, session=1, t_us=5_000), 6_000, ("127.0.0.1", 10)) is None
    assert rx.dropped["foreign"] == 1
    # another session while the first is alive: refused
    assert feed(rx, state(seq=50, session=2, t_us=6_000), 7_000) is None
    assert rx.dropped["session"] == 1
    # the first session silent for more than 100 ms: the new one (a restart) is taken, from 0
    assert feed(rx, state(seq=0, session=2, t_us=200_000), 201_000) is not None
    assert rx.session == 2
    # the old session is never taken back (a replay), even after a silence
    assert feed(rx, state(seq=7, session=1, t_us=500_000), 501_000) is None
    assert rx.dropped["session"] == 2
    # transit 1 ms so far; one of 61 ms is late, one of 30 ms is not
    assert feed(rx, state(seq=1, session=2, t_us=210_000), 271_000) is None
    assert rx.dropped["late"] == 1
    assert feed(rx, state(seq=2, session=2, t_us=215_000), 245_000) is not None


def test_receiver_late_baseline_restarts_after_a_clock_step():
    rx = Receiver((KIND_STATE,), late_s=0.05)
    assert feed(rx, state(seq=0, t_us=2_000_000), 2_001_000) is not None
    # the sender's clock stepped back by 1 s: everything looks 1 s late
    got = [feed(rx, state(seq=k, t_us=1_000_000 + 5000 * k), 2_001_000 + 5000 * k)
           for k in range(1, 20)]
    assert sum(g is None for g in got) == 10 and all(g is not None for g in got[10:])


def test_receiver_loss_and_jitter():
    rx = Receiver((KIND_STATE,), window=400)
    rng = random.Random(3)
    t = 0
    for k in range(1000):
        t = 5000 * k
        if rng.random() < 0.1:
            continue
        feed(rx, state(seq=k, t_us=t), t + 1000 + rng.randrange(0, 4000))
    assert 0.06 < rx.loss() < 0.14
    # uniform 0..4 ms transit: mean |D| = 4/3 ms
    assert 0.9 < rx.jitter_us / 1000 < 1.8


def test_reordering_is_not_loss():
    rx = Receiver((KIND_STATE,))
    order = [0, 2, 1, 3, 5, 4, 6, 8, 9]  # 7 never comes
    for i, seq in enumerate(order):
        feed(rx, state(seq=seq, t_us=5000 * i), 5000 * i + 1000)
    assert rx.dropped["out_of_order"] == 2 and rx.accepted == 7
    assert rx.gaps == 1 and rx.loss() == pytest.approx(1 / 10)


def test_impairment_loss_delay_and_order():
    imp = Impairment(loss=0.05, delay_s=0.02, jitter_s=0.005, seed=4)
    for k in range(10000):
        imp.push(k * 0.001, k)
    assert 0.04 < imp.lost / 10000 < 0.06
    assert imp.pop_due(0.0149) == []
    out = imp.pop_due(100.0)
    assert len(out) == 10000 - imp.lost and sorted(out) == sorted(set(out))
    assert out != sorted(out)  # jitter reorders
    with pytest.raises(ValueError):
        Impairment(loss=1.0)
    with pytest.raises(ValueError):
        Impairment(delay_s=0.001, jitter_s=0.002)


def test_udp_specs():
    assert parse_udp_spec("udp://127.0.0.1:9870") == ("127.0.0.1", 9870, "joint")
    assert parse_udp_spec("udp://localhost:1?mode=velocity") == ("localhost", 1, "velocity")
    for bad in ("udp://127.0.0.1", "udp://:80", "udp://h:99999", "udp://h:80?mode=fast",
                "udp://h:80?speed=1", "tcp://h:80", "udp://h:80/path", "udp://h:0"):
        with pytest.raises(ValueError):
            parse_udp_spec(bad)
    for bad in ("simulator", "", "udp://h"):
        with pytest.raises(ValueError):
            make_backend(bad)
    b = make_backend("udp://127.0.0.1:9?mode=velocity")
    try:
        assert b.mode == "velocity" and b.peer == ("127.0.0.1", 9)
    finally:
        b.close()
