"""One settings object for the server: addresses, the robot, the filter, paths, secrets.

Built by ``quadteleop serve`` from its flags (and ``QUADTELEOP_*`` environment variables), or
by tests directly::

    >>> s = Settings(port=0, viser_port=0)
    >>> s.check()
"""

from __future__ import annotations

import ipaddress
import os
from dataclasses import dataclass, field
from pathlib import Path

#: The repository's (or installed package's) shipped models.
PACKAGE_ROOT = Path(__file__).resolve().parents[1]
REPO_ROOT = PACKAGE_ROOT.parents[1]
MODELS_DIR = REPO_ROOT / "models"
WEB_DIR = REPO_ROOT / "web"
SYNTHETIC_DIR = REPO_ROOT / "recordings" / "synthetic"


def default_data_dir() -> Path:
    """``$QUADTELEOP_DATA``, else ``$XDG_DATA_HOME/quadteleop`` (``~/.local/share/quadteleop``).

    Outside the git tree, so recordings and user models never dirty it.
    """
    env = os.environ.get("QUADTELEOP_DATA")
    if env:
        return Path(env)
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "quadteleop"


class SettingsError(ValueError):
    """Settings the server refuses to start with."""


def is_loopback(host: str) -> bool:
    if host in ("localhost",):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass
class Settings:
    host: str = "127.0.0.1"
    port: int = 8000
    viser_port: int = 8080
    #: "sim" or "udp://HOST:PORT[?mode=joint|velocity]"
    backend: str = "sim"
    filter_mode: str = "learned"
    #: the learned filter's model file (default: models/filter/default.pt)
    model: str | None = None
    gait: str = "learned"
    token: str | None = field(default_factory=lambda: os.environ.get("QUADTELEOP_TOKEN") or None)
    data_dir: Path = field(default_factory=default_data_dir)
    #: extra origins allowed to open the WebSocket (besides the server's own host)
    allow_origins: tuple[str, ...] = ()
    #: state messages per second sent to each client
    state_hz: float = 50.0
    #: watchdog: the driver's silence (s) after which the raw command is zero
    watchdog_s: float = 0.3
    #: start the viser scene (tests of the protocol alone may skip it)
    viser: bool = True
    #: viser scene update rate (Hz)
    scene_hz: float = 30.0
    #: nice value for the training process (higher: yields to the loop)
    train_nice: int = 10
    #: nice value the loop process asks for (negative: needs root or CAP_SYS_NICE; if it is
    #: refused the loop runs at the normal priority). None leaves it alone.
    loop_nice: int | None = -10
    #: keep the web process off CPU 0, which the loop process is pinned to
    pin_web: bool = True
    #: how the loop waits between ticks: "spin" (polls; CPU 0 never idles), "sleep" (idles;
    #: saves a core's power), or "auto": on two or more CPUs, spin while a training job runs,
    #: and sleep otherwise
    loop_wait: str = "auto"

    def check(self) -> None:
        """Raise :class:`SettingsError` for settings that are unsafe or make no sense."""
        if not is_loopback(self.host) and not self.token:
            raise SettingsError(
                f"refusing to serve on {self.host}: a non-loopback address needs a token "
                "(--token T or QUADTELEOP_TOKEN); anyone on the network could drive the robot"
            )
        if self.filter_mode not in ("off", "learned", "smoother"):
            raise SettingsError(f"unknown filter {self.filter_mode!r}: off, learned or smoother")
        if not (self.backend == "sim" or self.backend.startswith("udp://")):
            raise SettingsError(f"unknown backend {self.backend!r}: sim or udp://HOST:PORT")
        if self.model is not None and not Path(self.model).is_file():
            raise SettingsError(f"no such filter model: {self.model}")
        from .loop_wait import WAIT_MODES

        if self.loop_wait not in WAIT_MODES:
            raise SettingsError(f"unknown loop wait {self.loop_wait!r}: auto, sleep or spin")
        if not 1.0 <= self.state_hz <= 200.0:
            raise SettingsError("state rate must be within 1 to 200 Hz")

    @property
    def loop_wait_mode(self) -> str:
        """``loop_wait`` for the loop: ``auto`` becomes ``sleep`` on one CPU (a polling loop
        there would starve the web process)."""
        if self.loop_wait == "auto" and (os.cpu_count() or 1) < 2:
            return "sleep"
        return self.loop_wait

    @property
    def model_path(self) -> Path:
        return Path(self.model) if self.model else MODELS_DIR / "filter" / "default.pt"
