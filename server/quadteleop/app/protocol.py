"""The WebSocket wire protocol: one pydantic model per message, a discriminated union per direction.

Frames are JSON text. ``docs/protocol.md`` shows every message with an example; a test parses
each example there against these models.

Client → server: :class:`InputMsg`, :class:`ControlMsg`, :class:`FilterMsg`
(:data:`ClientMessage`, parsed by :func:`parse_client`).

Server → client: :class:`WelcomeMsg`, :class:`StateMsg`, :class:`ErrorMsg`,
:class:`DriverMsg`, :class:`CueMsg` (:data:`ServerMessage`).

Units: v and r normalised to [-1, 1] (v > 0 forward, r > 0 turns right); robot pose in the
world frame (m, rad); speeds in m/s and rad/s; ``t`` in seconds of loop time;
``client_time`` in the client's own milliseconds, echoed back untouched.

Example::

    >>> msg = parse_client('{"type":"input","seq":1,"v":0.5,"r":0,"deadman":true,"client_time":12.5}')
    >>> msg.v
    0.5
"""

from __future__ import annotations

import json
import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

#: largest client frame (bytes); a bigger one closes the socket with 1009
MAX_FRAME_BYTES = 4096
FILTER_MODES = ("off", "learned", "smoother")
CONTROL_ACTIONS = ("take", "release", "estop", "clear", "reset")

FiniteUnit = Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


# -- client → server ------------------------------------------------------------------------
class InputMsg(_Strict):
    """The operator's command. Only the driver's inputs move the robot."""

    type: Literal["input"]
    seq: Annotated[int, Field(ge=0, le=2**53)]
    v: FiniteUnit
    r: FiniteUnit
    deadman: bool
    client_time: Annotated[float, Field(allow_inf_nan=False)]


class ControlMsg(_Strict):
    """take / release the drive, e-stop (anyone), clear the e-stop (driver), reset after a fall."""

    type: Literal["control"]
    action: Literal["take", "release", "estop", "clear", "reset"]
    force: bool = False


class FilterMsg(_Strict):
    """Switch the command filter (driver only)."""

    type: Literal["filter"]
    mode: Literal["off", "learned", "smoother"]


ClientMessage = Annotated[InputMsg | ControlMsg | FilterMsg, Field(discriminator="type")]
_client_adapter: TypeAdapter = TypeAdapter(ClientMessage)


class ProtocolError(ValueError):
    """A client frame that is not a valid message; ``code`` names the kind."""

    def __init__(self, code: str, message: str, seq: int | None = None) -> None:
        super().__init__(message)
        self.code, self.message, self.seq = code, message, seq


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not valid JSON: numbers must be finite")


def parse_client(text: str | bytes) -> InputMsg | ControlMsg | FilterMsg:
    """Parse and validate one client frame, or raise :class:`ProtocolError`.

    Codes: ``bad_json`` (not JSON, or NaN/Infinity literals), ``bad_message`` (not an object,
    unknown type, missing or wrong fields), ``out_of_range`` (a number outside its range).
    """
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ProtocolError("bad_json", f"not a JSON message: {str(exc)[:120]}") from None
    seq = None
    if isinstance(data, dict):
        s = data.get("seq")
        if isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= 2**53:
            seq = s
    if not isinstance(data, dict):
        raise ProtocolError("bad_message", "a message must be a JSON object", seq)
    kind = data.get("type")
    if kind not in ("input", "control", "filter"):
        raise ProtocolError(
            "unknown_type", f"unknown message type {str(kind)[:40]!r}; "
            "expected 'input', 'control' or 'filter'", seq)
    # JSON integers are fine where floats are expected; strict mode would refuse them
    for key in ("v", "r", "client_time"):
        val = data.get(key)
        if isinstance(val, int) and not isinstance(val, bool):
            data[key] = float(val)
    try:
        return _client_adapter.validate_python(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"][1:]) or "message"
        code = "out_of_range" if err["type"] in (
            "greater_than_equal", "less_than_equal", "finite_number") else "bad_message"
        raise ProtocolError(code, f"{kind}: {where}: {err['msg']}", seq) from None


# -- server → client ------------------------------------------------------------------------
class Command(BaseModel):
    v: float
    r: float


class RobotInfo(BaseModel):
    x: float  # m, world
    y: float  # m, world
    yaw: float  # rad
    roll: float  # rad
    pitch: float  # rad
    forward_speed: float  # m/s, heading frame
    yaw_rate: float  # rad/s, z up
    fell: bool


class SafetyInfo(BaseModel):
    estop: bool
    watchdog: bool
    deadman: bool
    reason: str | None = None
    #: the hardware link (bridge backends only): ok, reason, statistics
    link: dict[str, Any] | None = None


class FilterInfo(BaseModel):
    mode: Literal["off", "learned", "smoother"]
    model: str | None = None


class LoopInfo(BaseModel):
    hz: float
    p99_period_error_ms: float
    overruns: int
    p50_period_error_ms: float | None = None
    max_period_error_ms: float | None = None
    ticks: int | None = None
    #: how the loop waits between ticks: "spin" or "sleep" (``serve --loop-wait``)
    wait: str | None = None


class Echo(BaseModel):
    seq: int
    client_time: float


class StateMsg(BaseModel):
    """The robot, the commands and the safety state, at 50 Hz."""

    type: Literal["state"]
    t: float
    raw: Command
    filtered: Command
    robot: RobotInfo
    safety: SafetyInfo
    driver: str | None
    filter: FilterInfo
    loop: LoopInfo
    echo: Echo | None
    #: this connection's role: "driver" or "viewer"
    role: Literal["driver", "viewer"] | None = None
    #: the backend's name ("sim" or "udp://…")
    backend: str | None = None
    #: the training job, if any (issue 14)
    job: dict[str, Any] | None = None
    #: the take being recorded, if any (issue 14)
    recording: dict[str, Any] | None = None
    #: the take being replayed, if any
    replay: dict[str, Any] | None = None


class WelcomeMsg(BaseModel):
    type: Literal["welcome"]
    client_id: str
    #: the last 10 s of states, oldest first, at up to 50 Hz
    history: list[StateMsg]
    server: dict[str, Any] | None = None


class ErrorMsg(BaseModel):
    type: Literal["error"]
    code: str
    message: str
    seq: int | None = None


class DriverMsg(BaseModel):
    """Who drives changed. ``previous`` is told with ``reason`` (released, taken, disconnected)."""

    type: Literal["driver"]
    driver: str | None
    previous: str | None
    reason: str


class CueMsg(BaseModel):
    """A guided manoeuvre's countdown: ``go_t`` is the loop time (s) of "go"."""

    type: Literal["cue"]
    manoeuvre: Literal["to_max", "halt", "reversal"]
    phase: Literal["countdown", "go", "done", "cancelled"]
    go_t: float
    t: float
    target: Command
    start: Command | None = None
    take: str | None = None


ServerMessage = Annotated[
    WelcomeMsg | StateMsg | ErrorMsg | DriverMsg | CueMsg, Field(discriminator="type")
]
server_adapter: TypeAdapter = TypeAdapter(ServerMessage)


def finite(x: float) -> float:
    """``x`` if finite, else 0.0 (states never carry NaN: JSON has no NaN)."""
    return x if math.isfinite(x) else 0.0
