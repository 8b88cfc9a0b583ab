"""Both ends of the link: receiving (checks, drop counts, link statistics) and impairments.

:class:`Receiver` runs every datagram through the same checks, in this order, and counts
each refusal under one name of ``DROP_KINDS``:

1. ``foreign``: from an address other than the expected peer (when one is set);
2. the decoder (``protocol.decode``): truncated, oversize, bad_magic, version, kind, crc,
   invalid; and ``kind`` also for a valid packet of a kind this end does not take;
3. ``session``: a sender session other than the current one while the current one is alive
   (a valid packet within ``session_timeout_s``), or one that was current before (a replay);
   a new session is taken once the old one has been silent that long (a restarted peer);
4. ``duplicate``: a seq already seen (the last 1024 are remembered);
   ``out_of_order``: older than the newest accepted seq (only the newest state counts);
5. ``late``: its one-way transit (our receive time minus its ``t_us``) exceeds the smallest
   transit of the last 2 s by more than ``late_s``; the clocks need no sync because only
   differences count. Ten late packets in a row restart the baseline (a clock step).

Statistics: RFC 3550 interarrival jitter of the accepted packets (µs), ``gaps`` (seqs never
received so far) and loss: the share of the last ``window`` seqs never received (packets
that came out of order were delivered, so they do not count as lost).
"""

from __future__ import annotations

import heapq
import random
import socket
import struct
import sys
import time
from collections import deque

from quadteleop.bridge.protocol import DECODE_ERRORS, MAX_SIZE, Packet, PacketError, decode

DROP_KINDS = ("crc", "truncated", "late", "duplicate", "out_of_order", "bad_magic", "version",
              *(k for k in DECODE_ERRORS if k not in ("crc", "truncated", "bad_magic",
                                                      "version")),
              "session", "foreign")

#: SO_TIMESTAMPNS (Linux): the kernel's receive time of each datagram, wall clock
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TS = struct.Struct("qq")
_ANC = socket.CMSG_SPACE(_TS.size)
RECV_BUFSIZE = MAX_SIZE + 64
#: seqs remembered behind the newest (duplicates, and the loss window)
SEEN = 1024
_SEEN_MASK = (1 << SEEN) - 1


def now_us() -> int:
    """The wall clock in µs: what ``t_us`` carries and what receive times are compared to."""
    return time.time_ns() // 1000


def open_socket(bind: tuple[str, int], rcvbuf: int = 1 << 20) -> socket.socket:
    """A non-blocking UDP socket bound to ``bind`` with kernel receive timestamps on."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    if sys.platform.startswith("linux"):
        try:
            s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        except OSError:
            pass
    s.bind(bind)
    s.setblocking(False)
    return s


def recv_one(sock: socket.socket) -> tuple[bytes, tuple, int, bool] | None:
    """One datagram, or None if none waits: (data, address, receive time µs, cut short).

    The receive time is the kernel's timestamp when available, else the time of this call.
    """
    try:
        data, anc, flags, addr = sock.recvmsg(RECV_BUFSIZE, _ANC)
    except (BlockingIOError, InterruptedError):
        return None
    except OSError:  # e.g. ICMP errors reported on the socket: no datagram
        return None
    t_us = None
    for level, kind, cdata in anc:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(cdata) >= _TS.size:
            sec, nsec = _TS.unpack_from(cdata)
            t_us = sec * 1_000_000 + nsec // 1000
    return data, addr, (t_us if t_us is not None else now_us()), bool(flags & socket.MSG_TRUNC)


class Receiver:
    """Checks and counts what arrives from one peer (see the module docstring)."""

    def __init__(self, accept_kinds: tuple[int, ...], session_timeout_s: float = 0.1,
                 late_s: float = 0.05, window: int = 1000) -> None:
        self.accept_kinds = accept_kinds
        self.session_timeout_us = int(session_timeout_s * 1e6)
        self.late_us = int(late_s * 1e6)
        self.dropped = {k: 0 for k in DROP_KINDS}
        self.rx = 0  # datagrams seen
        self.accepted = 0
        self.gaps = 0  # seqs skipped by the accepted sequence
        self.peer: tuple | None = None  # expected source address (None: anyone)
        self.session: int | None = None
        self.newest_seq = -1
        self.last_valid_us: int | None = None  # our receive time of the newest accepted
        self.jitter_us = 0.0
        self.window = min(window, SEEN)
        self._seen = 0  # bit i: seq newest_seq - i arrived (accepted or out of order)
        self._first_seq = 0
        self._retired: deque[int] = deque(maxlen=16)  # sessions never to be taken back
        self._reset_transit()

    def _reset_transit(self) -> None:
        self._min_cur = self._min_prev = None
        self._last_transit = None
        self._late_run = 0
        self._count = 0

    def _new_session(self, session: int) -> None:
        if self.session is not None:
            self._retired.append(self.session)
        self.session = session
        self.newest_seq = -1
        self._seen = 0
        self._reset_transit()

    def drop(self, kind: str) -> None:
        self.dropped[kind] = self.dropped.get(kind, 0) + 1

    def feed(self, data: bytes, addr: tuple, recv_us: int, cut: bool = False) -> Packet | None:
        """One datagram in; the packet if it passes every check, else None (counted)."""
        self.rx += 1
        if self.peer is not None and addr[:2] != self.peer:
            self.drop("foreign")
            return None
        if cut:
            self.drop("oversize")
            return None
        try:
            p = decode(data)
        except PacketError as exc:
            self.drop(exc.kind)
            return None
        if p.kind not in self.accept_kinds:
            self.drop("kind")
            return None
        if p.session != self.session:
            alive = (self.last_valid_us is not None
                     and recv_us - self.last_valid_us < self.session_timeout_us)
            if (self.session is not None and alive) or p.session in self._retired:
                self.drop("session")
                return None
            self._new_session(p.session)
        d = self.newest_seq - p.seq
        if d >= 0:
            if d < SEEN and self._seen >> d & 1:
                self.drop("duplicate")
            else:
                self.drop("out_of_order")
                if d < SEEN:  # it was not lost, only late to arrive
                    self._seen |= 1 << d
                    self.gaps -= 1
            return None
        if self._late(recv_us - p.t_us):
            self.drop("late")
            return None
        if self.newest_seq >= 0:
            self.gaps += -d - 1
        else:
            self._first_seq = p.seq
        self._seen = ((self._seen << -d) | 1) & _SEEN_MASK if -d < SEEN else 1
        self.newest_seq = p.seq
        self.accepted += 1
        self.last_valid_us = recv_us
        return p

    def _late(self, transit: int) -> bool:
        base = min(x for x in (self._min_cur, self._min_prev, transit) if x is not None)
        late = transit - base > self.late_us
        if late:
            self._late_run += 1
            if self._late_run >= 10:
                self._reset_transit()
            return True
        self._late_run = 0
        if self._last_transit is not None:  # RFC 3550: J += (|D| - J) / 16
            self.jitter_us += (abs(transit - self._last_transit) - self.jitter_us) / 16.0
        self._last_transit = transit
        self._min_cur = transit if self._min_cur is None else min(self._min_cur, transit)
        self._count += 1
        if self._count >= 200:  # about 1 s of packets per bucket, two buckets kept
            self._min_prev, self._min_cur, self._count = self._min_cur, None, 0
        return False

    def loss(self) -> float:
        """Share of the last ``window`` seqs (up to the newest) never received: neither
        accepted nor arrived out of order (those were delivered, only too late to use)."""
        if self.newest_seq < 0:
            return 0.0
        span = min(self.window, self.newest_seq - self._first_seq + 1)
        if span < 2:
            return 0.0
        got = (self._seen & ((1 << span) - 1)).bit_count()
        return max(0.0, 1.0 - got / span)

    def age_us(self, now: int) -> int | None:
        """µs since the newest accepted packet (None: never)."""
        return None if self.last_valid_us is None else now - self.last_valid_us


class Impairment:
    """Bad Wi-Fi on loopback: drop with probability ``loss``, delay by ``delay_s`` ± a
    uniform ``jitter_s``. Packets are held in a heap by due time until due (so jitter can
    reorder them, as a real link does)."""

    def __init__(self, loss: float = 0.0, delay_s: float = 0.0, jitter_s: float = 0.0,
                 seed: int | None = None) -> None:
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be within [0, 1), got {loss}")
        if delay_s < 0 or jitter_s < 0 or jitter_s > delay_s:
            raise ValueError("need delay >= jitter >= 0 (ms)")
        self.loss, self.delay_s, self.jitter_s = loss, delay_s, jitter_s
        self.rng = random.Random(seed)
        self.held: list[tuple[float, int, object]] = []
        self.lost = 0
        self._n = 0

    @property
    def active(self) -> bool:
        return self.loss > 0 or self.delay_s > 0

    def push(self, now_s: float, item: object) -> None:
        """Offer an item at ``now_s`` (s): dropped or held until its due time."""
        if self.loss and self.rng.random() < self.loss:
            self.lost += 1
            return
        due = now_s + self.delay_s + (self.rng.uniform(-self.jitter_s, self.jitter_s)
                                      if self.jitter_s else 0.0)
        self._n += 1
        heapq.heappush(self.held, (due, self._n, item))

    def pop_due(self, now_s: float) -> list[object]:
        """The items due by ``now_s``, in due order."""
        out = []
        while self.held and self.held[0][0] <= now_s:
            out.append(heapq.heappop(self.held)[2])
        return out

    def next_due(self) -> float | None:
        return self.held[0][0] if self.held else None
