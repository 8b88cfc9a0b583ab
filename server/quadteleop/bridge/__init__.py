"""Backends: the interface every robot (simulated or real) implements, and the UDP bridge.

``make_backend(spec)`` builds one from its name: ``"sim"`` (the embedded pybullet Stoch 2)
or ``"udp://HOST:PORT[?mode=joint|velocity]"`` (the hardware bridge, :mod:`.udp`).

Example::

    >>> robot = make_backend("udp://127.0.0.1:9870?mode=velocity")
"""

from __future__ import annotations

from urllib.parse import parse_qs, urlsplit

from quadteleop.bridge.interface import FALL_HEIGHT, FALL_TILT, Backend, RobotState, is_fallen

__all__ = ["Backend", "FALL_HEIGHT", "FALL_TILT", "RobotState", "is_fallen", "make_backend",
           "parse_udp_spec"]


def parse_udp_spec(spec: str) -> tuple[str, int, str]:
    """``udp://HOST:PORT[?mode=joint|velocity]`` → (host, port, mode); ``ValueError`` if not."""
    parts = urlsplit(spec)
    if parts.scheme != "udp" or parts.path not in ("", "/") or parts.fragment:
        raise ValueError(f"not a bridge address: {spec!r} (udp://HOST:PORT[?mode=joint|velocity])")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        raise ValueError(f"bad port in {spec!r}") from None
    if not host or port is None or port == 0:
        raise ValueError(f"{spec!r} needs a host and a port 1..65535")
    query = parse_qs(parts.query, keep_blank_values=True, strict_parsing=False)
    unknown = set(query) - {"mode"}
    if unknown:
        raise ValueError(f"unknown option(s) {sorted(unknown)} in {spec!r}: only mode")
    modes = query.get("mode", ["joint"])
    if len(modes) != 1 or modes[0] not in ("joint", "velocity"):
        raise ValueError(f"mode must be joint or velocity in {spec!r}")
    return host, port, modes[0]


def make_backend(spec: str) -> Backend:
    """A backend from its name: ``"sim"`` or ``"udp://HOST:PORT[?mode=joint|velocity]"``."""
    if spec == "sim":
        from quadteleop.sim.backend import PybulletBackend

        return PybulletBackend()
    if isinstance(spec, str) and spec.startswith("udp:"):
        from quadteleop.bridge.udp import UdpBackend

        host, port, mode = parse_udp_spec(spec)
        return UdpBackend(host, port, mode=mode)
    raise ValueError(f"unknown backend {spec!r}: sim or udp://HOST:PORT[?mode=joint|velocity]")
