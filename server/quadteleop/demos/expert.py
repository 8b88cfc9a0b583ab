"""The scripted expert: novice/expert pairs for the paper's three manoeuvres.

No human expert ships with the project, so demonstrations are synthesised. The
novice moves the sticks abruptly (a step with a short rise of 0-50 ms). The
expert is a *causal* system driven by the novice's commands, with one fixed
style (:class:`ExpertStyle`); each novice increment is answered by one rule:

* ``v`` moving away from zero (speeding up): a linear ramp over ``v_rise_s``;
* ``v`` moving toward zero (slowing down): an exponential approach, ``v_tau_s``;
* ``r`` moving away from zero from rest or in the same sign as the expert's
  current ``r``: followed at once;
* ``r`` moving against the expert's current ``r`` (easing off or reversing):
  a linear ramp over ``r_ramp_s``;
* when the novice's ``r`` changes sign, the expert's ``v`` dips by a factor
  ``1 - dip_depth * sin^2(pi s / dip_s)`` for ``s`` in [0, dip_s].

This reproduces the paper's manoeuvres (section III-A): (1) ``to_max``: r at once,
v gradually; (2) ``halt``: r gradually, v exponentially; (3) ``reversal``: v dips
while r crosses over. The expert is time invariant, and scale and sign
equivariant per channel, as the paper assumes of its experts (section V-C).

Example::

    >>> pair = make_manoeuvre("reversal", v=0.8, r=1.0)
    >>> pairs = synth_pairs(12, seed=0)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .formats import DT_S, Pair

MANOEUVRES = ("to_max", "halt", "reversal")


@dataclass(frozen=True)
class ExpertStyle:
    """Time constants (s) and dip depth (fraction of v) of the scripted expert."""

    #: Chosen by a sweep of styles through the simulator on the shipped learned gait
    #: (2026-12-13, third session; docs/evaluation.md, "The scripted expert"): a 0.4 s r
    #: reversal with a shallow 10 % dip over 0.3 s and a 0.6 s v ramp rock less than the
    #: classic smoother and reach the target sooner. The earlier styles (a 1.2 s reversal with
    #: a 30 % dip over 1.0 s and a 0.8 s v ramp; before that 0.5 s with a 60 % dip over 0.6 s)
    #: were as stable but slower, or no more stable than an abrupt flip on the earlier gait.
    v_rise_s: float = 0.6
    v_tau_s: float = 0.15
    r_ramp_s: float = 0.4
    dip_s: float = 0.3
    dip_depth: float = 0.1

    def to_dict(self) -> dict:
        return asdict(self)


def novice_steps(
    events: list[tuple[float, float, float]],
    n: int,
    start: tuple[float, float] = (0.0, 0.0),
    rise_s: float | list[float] = 0.02,
) -> np.ndarray:
    """A novice's commands: steps to targets ``(t_s, v, r)`` with a linear rise of ``rise_s``.

    Returns an (n, 2) array of (v, r) at 200 Hz.
    """
    t = DT_S * np.arange(n)
    out = np.empty((n, 2))
    out[:] = start
    cur = np.asarray(start, dtype=np.float64)
    rises = rise_s if isinstance(rise_s, list) else [rise_s] * len(events)
    for (te, ve, re_), rs in zip(events, rises, strict=True):
        tgt = np.array([ve, re_])
        frac = np.clip((t - te) / max(rs, 1e-9), 0.0, 1.0)[:, None]
        seg = t >= te
        out[seg] = cur + (tgt - cur) * frac[seg]
        cur = tgt
    return np.clip(out, -1.0, 1.0)


def expert_response(novice: np.ndarray, style: ExpertStyle | None = None) -> np.ndarray:
    """The scripted expert's commands for a novice series (n, 2); causal, sample by sample."""
    style = style or ExpertStyle()
    x = np.asarray(novice, dtype=np.float64)
    n = x.shape[0]
    t_len = int(round(1.25 / DT_S)) + 1  # responses settle within the 1.25 s window
    s = DT_S * np.arange(1, t_len + 1)
    ramp_v = np.clip(s / style.v_rise_s, 0.0, 1.0)
    expo_v = 1.0 - np.exp(-s / style.v_tau_s)
    ramp_r = np.clip(s / style.r_ramp_s, 0.0, 1.0)
    ks = np.arange(int(round(style.dip_s / DT_S)) + 1) * DT_S
    bump = np.sin(np.pi * ks / style.dip_s) ** 2

    dv = np.zeros((2, n))  # v increments: [ramp rule, exponential rule]
    dr = np.zeros((2, n))  # r increments: [at once, ramp]
    v_base = np.empty(n)
    r_exp = np.empty(n)
    dip = np.zeros(n + bump.size)
    v_base[0], r_exp[0] = x[0]
    last_sign_r = np.sign(x[0, 1])
    for i in range(1, n):
        lo = max(1, i - t_len + 1)
        k = i - np.arange(lo, i + 1)  # 0 for the current increment
        # state before this increment
        vb_prev = v_base[i - 1]
        re_prev = r_exp[i - 1]
        ddv = x[i, 0] - x[i - 1, 0]
        ddr = x[i, 1] - x[i - 1, 1]
        if ddv != 0.0:
            if ddv * vb_prev >= 0.0 and abs(x[i, 0]) >= abs(x[i - 1, 0]):
                dv[0, i] = ddv
            else:
                dv[1, i] = ddv
        if ddr != 0.0:
            if ddr * re_prev >= 0.0:
                dr[0, i] = ddr
            else:
                dr[1, i] = ddr
        sgn = np.sign(x[i, 1])
        if sgn != 0 and last_sign_r != 0 and sgn != last_sign_r:
            dip[i : i + bump.size] = np.maximum(dip[i : i + bump.size], bump)
        if sgn != 0:
            last_sign_r = sgn
        v_base[i] = (
            x[0, 0]
            + dv[0, :lo].sum()
            + dv[1, :lo].sum()
            + dv[0, lo : i + 1] @ ramp_v[k]
            + dv[1, lo : i + 1] @ expo_v[k]
        )
        r_exp[i] = x[0, 1] + dr[0, : i + 1].sum() + dr[1, :lo].sum() + dr[1, lo : i + 1] @ ramp_r[k]
    v = v_base * (1.0 - style.dip_depth * dip[:n])
    return np.clip(np.stack([v, r_exp], axis=1), -1.0, 1.0)


def make_manoeuvre(
    name: str,
    v: float = 1.0,
    r: float = 1.0,
    t_event_s: float = 1.5,
    duration_s: float = 4.0,
    rise_s: float = 0.02,
    style: ExpertStyle | None = None,
    noise: float = 0.0,
    seed: int = 0,
) -> Pair:
    """One novice/expert pair of a named manoeuvre.

    ``name``: ``"to_max"`` (rest to (v, r)), ``"halt"`` ((v, r) to rest) or
    ``"reversal"`` ((v, r) to (v, -r)). ``v``, ``r``: amplitudes (normalised, signed).
    ``t_event_s``: when the novice moves; ``rise_s``: the novice's rise time;
    ``noise``: std of Gaussian jitter on the novice sticks (the expert answers the
    jittered input too, so it stays a causal function of the novice).
    """
    n = int(round(duration_s / DT_S))
    if name == "to_max":
        start, target = (0.0, 0.0), (v, r)
    elif name == "halt":
        start, target = (v, r), (0.0, 0.0)
    elif name == "reversal":
        start, target = (v, r), (v, -r)
    else:
        raise ValueError(f"unknown manoeuvre {name!r}; choose from {', '.join(MANOEUVRES)}")
    nov = novice_steps([(t_event_s, *target)], n, start=start, rise_s=rise_s)
    if noise > 0:
        rng = np.random.default_rng(seed)
        nov = np.clip(nov + rng.normal(0.0, noise, nov.shape), -1.0, 1.0)
    exp = expert_response(nov, style)
    return Pair.from_arrays(nov, exp, manoeuvre=name, source="synthetic")


def _random_mixture(rng: np.random.Generator, style: ExpertStyle) -> Pair:
    """A take chaining several manoeuvres with random amplitudes, timings and signs."""
    n_events = int(rng.integers(3, 6))
    t = float(rng.uniform(0.5, 1.5))
    events = []
    cur = (0.0, 0.0)
    for _ in range(n_events):
        kind = rng.choice(["to_max", "halt", "reversal", "change"])
        a_v = float(rng.uniform(0.3, 1.0)) * rng.choice([1.0, 1.0, 1.0, -1.0])
        a_r = float(rng.uniform(0.3, 1.0)) * rng.choice([1.0, -1.0])
        if kind == "halt" and cur == (0.0, 0.0):
            kind = "to_max"
        if kind == "reversal" and cur[1] == 0.0:
            kind = "to_max"
        if kind == "to_max":
            tgt = (a_v, a_r)
        elif kind == "halt":
            tgt = (0.0, 0.0)
        elif kind == "reversal":
            tgt = (cur[0] if cur[0] != 0 else a_v, -cur[1])
        else:
            tgt = (a_v, a_r)
        events.append((t, *tgt))
        cur = tgt
        t += float(rng.uniform(1.4, 2.4))
    n = int(round((t + 0.2) / DT_S))
    rises = [float(rng.uniform(0.0, 0.05)) for _ in events]
    nov = novice_steps(events, n, rise_s=rises)
    return Pair.from_arrays(nov, expert_response(nov, style), manoeuvre="mixture")


def synth_pairs(
    n: int, seed: int = 0, style: ExpertStyle | None = None, mixtures: bool = True
) -> list[Pair]:
    """``n`` synthetic pairs: the three manoeuvres in turn (then mixtures, if enabled).

    Amplitudes (0.3-1.0), signs, event times and novice rise times (0-50 ms) are
    random; the expert's style is fixed (``style``). Deterministic for a seed.
    """
    style = style or ExpertStyle()
    rng = np.random.default_rng(seed)
    out: list[Pair] = []
    for i in range(n):
        kind = i % 4 if mixtures else i % 3
        if kind == 3:
            out.append(_random_mixture(rng, style))
            continue
        name = MANOEUVRES[kind]
        a_v = float(rng.uniform(0.3, 1.0)) * float(rng.choice([1.0, 1.0, 1.0, -1.0]))
        a_r = float(rng.uniform(0.3, 1.0)) * float(rng.choice([1.0, -1.0]))
        out.append(
            make_manoeuvre(
                name,
                v=a_v,
                r=a_r,
                t_event_s=float(rng.uniform(0.8, 2.0)),
                duration_s=4.0,
                rise_s=float(rng.uniform(0.0, 0.05)),
                style=style,
            )
        )
    return out


def smooth_expert_response(
    novice: np.ndarray, omega: float = 6.0, r_rate: float = 4.0, dip: float = 0.5
) -> np.ndarray:
    """A *second* scripted expert with another style, kept apart to check generalisation.

    v follows a critically damped second-order low-pass (natural frequency ``omega``
    rad/s); r is rate limited to ``r_rate`` per second; while r slews, v is reduced
    by up to ``dip`` in proportion to the slew rate (smoothed, 0.1 s). Nothing in training uses it.
    """
    x = np.asarray(novice, dtype=np.float64)
    n = x.shape[0]
    out = np.empty((n, 2))
    y, dy = x[0, 0], 0.0
    r = x[0, 1]
    lim = r_rate * DT_S
    slew = 0.0  # smoothed slew fraction in [0, 1]
    a = 1.0 - np.exp(-DT_S / 0.1)
    for i in range(n):
        # semi-implicit Euler on y'' = omega^2 (u - y) - 2 omega y'
        dy += DT_S * (omega**2 * (x[i, 0] - y) - 2.0 * omega * dy)
        y += DT_S * dy
        step = float(np.clip(x[i, 1] - r, -lim, lim))
        r += step
        slew += a * (abs(step) / lim - slew)
        out[i, 0] = y * (1.0 - dip * slew)
        out[i, 1] = r
    return np.clip(out, -1.0, 1.0)
