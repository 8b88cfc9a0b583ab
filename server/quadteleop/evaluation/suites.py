"""Evaluation suites: novice command sequences (and the scripted expert's answer) to replay.

A :class:`Case` is one manoeuvre to run in the simulator: the novice's commands and the
expert's commands for the same manoeuvre, both (N, 2) arrays of normalised (v̂, r̂) at 200 Hz.

Every case starts with the robot standing. Manoeuvres that start from motion (``halt``,
``reversal``) get a *lead-in*: the same gentle ramp for novice and expert (a raised-cosine
from rest to the start command over ``LEADIN_RAMP_S``, then held for ``LEADIN_HOLD_S``), so
the robot is walking steadily at the start command before the manoeuvre begins and every
source arrives there the same way. Measurements are taken from the manoeuvre's event on
(``Case.t_event_s``); a fall during the lead-in still counts as a fall.

Suites:

* ``paper`` -- the paper's three manoeuvres (section III-A): ``to_max`` (rest to (v, r)),
  ``halt`` ((v, r) to rest) and ``reversal`` ((v, r) to (v, -r)), each at the amplitudes
  :data:`PAPER_AMPLITUDES` and novice rise times :data:`PAPER_RISES_S`; ``halt`` and
  ``reversal`` also at two points of the trot cycle (:data:`PAPER_PHASES_S`): 30 cases.
* ``random`` -- :data:`RANDOM_CASES` novice sequences drawn from a seed: from rest, 3-5
  stick moves (new (v, r), halt, reversal of r), random amplitudes 0.3-1.0, random signs,
  1.4-2.4 s apart, novice rise 0-50 ms; the expert is the scripted expert's answer.
* ``tiny`` -- one short ``to_max`` and one short ``reversal`` (for tests).

Example::

    >>> cases = paper_suite()
    >>> cases[0].name, cases[0].novice.shape
    ('to_max_v1.0_r+1.0_rise0.00', (800, 2))
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadteleop.demos import DT_S, make_manoeuvre
from quadteleop.demos.expert import ExpertStyle, expert_response, novice_steps

#: Paper suite amplitudes (v̂, r̂) of the manoeuvres.
PAPER_AMPLITUDES: tuple[tuple[float, float], ...] = ((1.0, 1.0), (1.0, -1.0), (0.6, 0.6))
#: Paper suite novice rise times (s): an instant step and a quick 0.1 s flick.
PAPER_RISES_S: tuple[float, ...] = (0.0, 0.1)
#: Paper suite extra lead-in hold (s) for the manoeuvres from motion: moves the event to
#: another point of the trot cycle (0.1 s = a quarter cycle at 2.5 Hz). A manoeuvre from rest
#: always starts the trot at phase 0, so ``to_max`` has no such variants.
PAPER_PHASES_S: tuple[float, ...] = (0.0, 0.1)
#: Lead-in for manoeuvres that start from motion (s).
LEADIN_RAMP_S = 1.5
LEADIN_HOLD_S = 1.5
#: Standing time before a manoeuvre from rest (s).
STAND_S = 0.5
#: Time after the event that is simulated and measured (s).
AFTER_EVENT_S = 3.5
#: Number of sequences in the random suite.
RANDOM_CASES = 12
SUITES = ("paper", "random", "tiny")


@dataclass
class Case:
    """One manoeuvre to replay: novice and expert commands (N, 2), normalised, 200 Hz.

    ``t_event_s``: when the manoeuvre begins (measurements start here);
    ``start`` / ``target``: the command before and after the manoeuvre (v̂, r̂);
    ``manoeuvre``: ``to_max`` | ``halt`` | ``reversal`` | ``mixture``;
    ``t_last_event_s``: the last stick move, from which the time to the target is measured
    (a mixture has several; ``None``: the same as ``t_event_s``).
    """

    name: str
    manoeuvre: str
    novice: np.ndarray
    expert: np.ndarray | None
    t_event_s: float
    start: tuple[float, float]
    target: tuple[float, float]
    params: dict = field(default_factory=dict)
    t_last_event_s: float | None = None

    @property
    def n(self) -> int:
        return int(self.novice.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n * DT_S

    def to_dict(self) -> dict:
        """JSON-able description (without the series)."""
        return {
            "name": self.name,
            "manoeuvre": self.manoeuvre,
            "t_event_s": self.t_event_s,
            "t_last_event_s": self.t_event_s
            if self.t_last_event_s is None
            else self.t_last_event_s,
            "start": list(self.start),
            "target": list(self.target),
            "duration_s": self.duration_s,
            "params": dict(self.params),
        }


def _leadin(start: tuple[float, float], extra_hold_s: float = 0.0) -> np.ndarray:
    """Rest → ``start`` by a raised-cosine ramp, then hold; (N, 2)."""
    n_ramp = int(round(LEADIN_RAMP_S / DT_S))
    n_hold = int(round((LEADIN_HOLD_S + extra_hold_s) / DT_S))
    s = 0.5 - 0.5 * np.cos(np.pi * np.arange(n_ramp) / n_ramp)
    ramp = s[:, None] * np.asarray(start)[None, :]
    hold = np.repeat(np.asarray(start, dtype=float)[None, :], n_hold, axis=0)
    return np.concatenate([ramp, hold])


def manoeuvre_case(
    manoeuvre: str,
    v: float = 1.0,
    r: float = 1.0,
    rise_s: float = 0.0,
    after_event_s: float = AFTER_EVENT_S,
    phase_s: float = 0.0,
    style: ExpertStyle | None = None,
) -> Case:
    """One paper manoeuvre as a :class:`Case` (built with :func:`quadteleop.demos.make_manoeuvre`).

    ``rise_s``: the novice's rise time; ``phase_s``: extra lead-in hold before a manoeuvre
    from motion (shifts the event within the trot cycle); ``after_event_s``: run length
    after the event; ``style``: the scripted expert's style (default :class:`ExpertStyle`).
    """
    lead = STAND_S if manoeuvre == "to_max" else 0.0
    pair = make_manoeuvre(
        manoeuvre,
        v=v,
        r=r,
        t_event_s=lead if lead > 0 else 0.0,
        duration_s=lead + after_event_s,
        rise_s=max(rise_s, 1e-9),
        style=style,
    )
    nov = np.stack([pair.novice.v, pair.novice.r], axis=1)
    exp = np.stack([pair.expert.v, pair.expert.r], axis=1)
    if manoeuvre == "to_max":
        start, target, t_event = (0.0, 0.0), (v, r), lead
    else:
        start = (v, r)
        target = (0.0, 0.0) if manoeuvre == "halt" else (v, -r)
        pre = _leadin(start, phase_s)
        nov = np.concatenate([pre, nov])
        exp = np.concatenate([pre, exp])
        t_event = pre.shape[0] * DT_S
    name = f"{manoeuvre}_v{v:.1f}_r{r:+.1f}_rise{rise_s:.2f}"
    if manoeuvre != "to_max":
        name += f"_ph{phase_s:.2f}"
    return Case(
        name,
        manoeuvre,
        nov,
        exp,
        t_event,
        start,
        target,
        {"v": v, "r": r, "rise_s": rise_s, "phase_s": phase_s},
    )


def paper_suite(
    amplitudes: tuple[tuple[float, float], ...] = PAPER_AMPLITUDES,
    rises_s: tuple[float, ...] = PAPER_RISES_S,
    phases_s: tuple[float, ...] = PAPER_PHASES_S,
    style: ExpertStyle | None = None,
) -> list[Case]:
    """The paper's three manoeuvres at each amplitude and novice rise time (and, for the
    manoeuvres from motion, each event phase)."""
    return [
        manoeuvre_case(m, v, r, rise, phase_s=ph, style=style)
        for m in ("to_max", "halt", "reversal")
        for v, r in amplitudes
        for rise in rises_s
        for ph in (phases_s if m != "to_max" else (0.0,))
    ]


def random_suite(
    seed: int = 0, n: int = RANDOM_CASES, style: ExpertStyle | None = None
) -> list[Case]:
    """``n`` random novice sequences from rest (see the module docstring); deterministic."""
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n):
        t = STAND_S
        cur = (0.0, 0.0)
        events, rises = [], []
        for _ in range(int(rng.integers(3, 6))):
            kind = str(rng.choice(["move", "halt", "reversal"]))
            a_v = float(rng.uniform(0.3, 1.0)) * float(rng.choice([1.0, 1.0, 1.0, -1.0]))
            a_r = float(rng.uniform(0.3, 1.0)) * float(rng.choice([1.0, -1.0]))
            if kind == "halt" and cur == (0.0, 0.0):
                kind = "move"
            if kind == "reversal" and cur[1] == 0.0:
                kind = "move"
            tgt = {
                "move": (a_v, a_r),
                "halt": (0.0, 0.0),
                "reversal": (cur[0] if cur[0] != 0 else a_v, -cur[1]),
            }[kind]
            events.append((t, *tgt))
            rises.append(float(rng.uniform(0.0, 0.05)) + 1e-9)
            cur = tgt
            t += float(rng.uniform(1.4, 2.4))
        n_samples = int(round((t + 0.6) / DT_S))
        nov = novice_steps(events, n_samples, rise_s=rises)
        exp = expert_response(nov, style)
        cases.append(
            Case(
                f"random_s{seed}_{i:02d}",
                "mixture",
                nov,
                exp,
                STAND_S,
                (0.0, 0.0),
                cur,
                {"seed": seed, "index": i, "events": [list(e) for e in events]},
                t_last_event_s=events[-1][0],
            )
        )
    return cases


def tiny_suite(style: ExpertStyle | None = None) -> list[Case]:
    """Two short cases for tests: a to_max and a reversal, 1.5 s after the event."""
    return [
        manoeuvre_case("to_max", 1.0, 1.0, 0.0, after_event_s=1.5, style=style),
        manoeuvre_case("reversal", 0.6, 0.6, 0.0, after_event_s=1.5, style=style),
    ]


def get_suite(name: str, seed: int = 0, style: ExpertStyle | None = None) -> list[Case]:
    """A suite by name: ``paper`` | ``random`` | ``tiny``; ``style``: the expert's style."""
    if name == "paper":
        return paper_suite(style=style)
    if name == "random":
        return random_suite(seed, style=style)
    if name == "tiny":
        return tiny_suite(style)
    raise ValueError(f"unknown suite {name!r}; choose from {', '.join(SUITES)}")
