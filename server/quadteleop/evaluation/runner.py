"""Run evaluation cases in the simulator, through the whole control loop, for each command source.

The loop is the dashboard's, at 200 Hz::

    command source (novice or expert series) -> filter.step -> controller.step -> backend

Sources (:data:`SOURCES`):

* ``raw``      -- the novice's commands, unfiltered (the naive case);
* ``learned``  -- the novice through the learned command filter (``load_filter(model)``,
  default ``"default"``: ``models/filter/default.pt``);
* ``smoother`` -- the novice through the classic nav2-style smoother
  (:class:`quadteleop.filter.RateLimiter` with its defaults: acceleration limits
  (v̂, r̂) = (1.25, 4.0) /s while |command| grows, (2.5, 4.0) /s while it shrinks or
  changes sign, per channel, not synchronised);
* ``lowpass``  -- the novice through a first-order low-pass, τ = 0.2 s (optional extra);
* ``expert``   -- the scripted expert's commands, replayed (the reference).

Example::

    >>> from quadteleop.evaluation import run_suite, summarise
    >>> results = run_suite("tiny", ["raw", "expert"], workers=1)
    >>> table = summarise(results)
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from quadteleop.fileio import default_workers

from .metrics import run_metrics
from .suites import Case, get_suite

SOURCES = ("raw", "learned", "smoother", "lowpass", "expert")
DEFAULT_SOURCES = ("raw", "learned", "smoother", "expert")
#: Description of each source for reports.
SOURCE_NOTES = {
    "raw": "novice commands, no filter",
    "learned": "novice through the learned filter",
    "smoother": "novice through the nav2-style rate limiter (RateLimiter defaults: "
    "accel 1.25 (v) / 4.0 (r) per s, decel 2.5 / 4.0 per s)",
    "lowpass": "novice through a first-order low-pass, tau = 0.2 s",
    "expert": "the scripted expert's commands for the same manoeuvre",
}
#: Reference walk on a constant command: raised-cosine ramp, hold, measure the last part (s).
REF_RAMP_S, REF_HOLD_S, REF_MEASURE_S = 1.5, 3.0, 2.0

_worker: dict = {}


def make_filter(source: str, model: str | None = None, smoother_scale: float = 1.0):
    """The command filter a source puts between the command series and the controller.

    ``smoother_scale`` multiplies the smoother's rate limits (< 1: a gentler smoother).
    """
    from quadteleop.filter import LowPassFilter, PassThrough, RateLimiter, load_filter

    if source in ("raw", "expert"):
        return PassThrough()
    if source == "learned":
        return load_filter(model or "default")
    if source == "smoother":
        if not (math.isfinite(smoother_scale) and smoother_scale > 0):
            raise ValueError(f"smoother scale must be a positive number, got {smoother_scale!r}")
        base = RateLimiter()
        return RateLimiter(
            max_accel=tuple(a * smoother_scale for a in base.max_accel),
            max_decel=tuple(d * smoother_scale for d in base.max_decel),
        )
    if source == "lowpass":
        return LowPassFilter(0.2)
    raise ValueError(f"unknown source {source!r}; choose from {', '.join(SOURCES)}")


def _foot_slip(backend) -> np.ndarray:
    """Horizontal speed (m/s) of each foot's contact point with the ground (0: no contact).

    The velocity of the material point of the lower link at the contact, ``v + ω × (p - c)``;
    zero for a foot that sticks or rolls.
    """
    import pybullet as pb

    out = np.zeros(len(backend.feet))
    cid = getattr(backend, "_cid", 0)
    contacts = pb.getContactPoints(backend.robot, backend.ground, physicsClientId=cid)
    links = sorted({cp[3] for cp in contacts if cp[3] in backend.feet})
    if not links:
        return out
    states = dict(
        zip(
            links,
            pb.getLinkStates(backend.robot, links, computeLinkVelocity=1, physicsClientId=cid),
        )
    )
    for cp in contacts:
        st = states.get(cp[3])
        if st is None:
            continue
        com, lin, ang = np.asarray(st[0]), np.asarray(st[6]), np.asarray(st[7])
        vp = lin + np.cross(ang, np.asarray(cp[5]) - com)
        k = backend.feet.index(cp[3])
        out[k] = max(out[k], math.hypot(vp[0], vp[1]))
    return out


def simulate(
    commands: np.ndarray,
    filt,
    controller,
    backend,
    expert: np.ndarray | None = None,
    stop_on_fall: bool = True,
) -> dict:
    """Replay ``commands`` (N, 2) through ``filt`` → ``controller`` → ``backend``; per-tick series.

    Returns a dict of lists: ``t`` (s), ``cmd_in`` / ``cmd_out`` (normalised, before and
    after the filter), ``expert_cmd``, ``roll``, ``pitch`` (rad), ``forward`` (m/s, heading
    frame), ``yaw_rate`` (rad/s, z-up), ``lin_vel`` (m/s, world), ``peak_torque`` (N m),
    ``saturated`` (bool), ``slip`` (m/s, summed over the feet in stance: in contact on this
    tick and the one before, so the touch-down impact is left out), ``contacts`` (4 bools);
    and ``fall_index``.
    """
    filt.reset()
    controller.reset()
    backend.reset()
    lim = getattr(backend, "torque_limit", math.inf)
    dt = backend.control_dt
    ser: dict = {
        k: []
        for k in (
            "t",
            "cmd_in",
            "cmd_out",
            "roll",
            "pitch",
            "forward",
            "yaw_rate",
            "lin_vel",
            "peak_torque",
            "saturated",
            "slip",
            "contacts",
        )
    }
    fall_index = None
    prev_contact = np.zeros(4, dtype=bool)
    for k in range(commands.shape[0]):
        vin, rin = float(commands[k, 0]), float(commands[k, 1])
        v, r = filt.step(vin, rin)
        backend.send_joint_targets(controller.step(v, r, dt))
        st = backend.step()
        fwd, _lat = st.heading_velocity()
        tau = float(np.max(np.abs(st.joint_torque)))
        ser["t"].append(st.t)
        ser["cmd_in"].append((vin, rin))
        ser["cmd_out"].append((v, r))
        ser["roll"].append(float(st.base_rpy[0]))
        ser["pitch"].append(float(st.base_rpy[1]))
        ser["forward"].append(fwd)
        ser["yaw_rate"].append(float(st.base_ang_vel[2]))
        ser["lin_vel"].append(tuple(float(x) for x in st.base_lin_vel))
        ser["peak_torque"].append(tau)
        ser["saturated"].append(tau >= lim - 1e-9)
        # stance slip: feet in contact on this tick and the one before (touch-down left out)
        contact = np.asarray(st.foot_contacts, dtype=bool)
        ser["slip"].append(float(np.sum(_foot_slip(backend)[contact & prev_contact])))
        prev_contact = contact
        ser["contacts"].append(tuple(bool(c) for c in contact))
        if st.fell and fall_index is None:
            fall_index = k
            if stop_on_fall:
                break
    ser["fall_index"] = fall_index
    ser["expert_cmd"] = None if expert is None else [tuple(x) for x in expert[: len(ser["t"])]]
    return ser


def reference_walk(v: float, r: float, controller, backend) -> dict:
    """Steady forward speed (m/s) and yaw rate (rad/s, z-up) the gait attains on (v̂, r̂).

    Raised-cosine ramp from rest over REF_RAMP_S, hold REF_HOLD_S; means over the last
    REF_MEASURE_S (a whole number of trot cycles).
    """
    from quadteleop.filter import PassThrough

    from .suites import DT_S

    n_ramp, n_hold = int(round(REF_RAMP_S / DT_S)), int(round(REF_HOLD_S / DT_S))
    s = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, n_ramp + 1) / n_ramp)
    cmd = np.concatenate([s[:, None] * np.array([v, r]), np.tile([v, r], (n_hold, 1))])
    ser = simulate(cmd, PassThrough(), controller, backend)
    m = int(round(REF_MEASURE_S / DT_S))
    return {
        "v": v,
        "r": r,
        "forward_speed": float(np.mean(ser["forward"][-m:])),
        "yaw_rate": float(np.mean(ser["yaw_rate"][-m:])),
        "fell": ser["fall_index"] is not None,
    }


# -- worker side ------------------------------------------------------------------------------
def _init_worker(
    gait: str | None, model: str | None, sim: dict | None = None, smoother_scale: float = 1.0
) -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    from quadteleop.gait.controller import DEFAULT_GAIT, GaitController
    from quadteleop.sim.backend import PybulletBackend

    _worker.clear()
    _worker["backend"] = PybulletBackend(**(sim or {}))
    _worker["controller"] = GaitController(gait or DEFAULT_GAIT)
    _worker["model"] = model
    _worker["smoother_scale"] = smoother_scale
    _worker["filters"] = {}


def _filter_for(source: str):
    filters = _worker["filters"]
    if source not in filters:
        filters[source] = make_filter(source, _worker["model"], _worker["smoother_scale"])
    return filters[source]


def _run_job(job: tuple) -> dict:
    kind = job[0]
    ctl, be = _worker["controller"], _worker["backend"]
    wall0 = time.perf_counter()
    if kind == "ref":
        out = reference_walk(job[1], job[2], ctl, be)
        out["wall_s"] = time.perf_counter() - wall0
        return out
    _, case, source = job
    series_in = case.expert if source == "expert" else case.novice
    if series_in is None:
        raise ValueError(f"case {case.name} has no expert series")
    ser = simulate(series_in, _filter_for(source), ctl, be, expert=case.expert)
    ser["wall_s"] = time.perf_counter() - wall0
    return ser


def _ref_key(v: float, r: float) -> tuple[float, float]:
    return (round(float(v), 6), round(float(r), 6))


def expert_style_from(fields_: dict):
    """An :class:`~quadteleop.demos.ExpertStyle` with ``fields_`` replacing its defaults.

    Raises ``ValueError`` naming any field the style does not have.
    """
    from dataclasses import fields

    from quadteleop.demos import ExpertStyle

    known = {f.name for f in fields(ExpertStyle)}
    bad = sorted(set(fields_) - known)
    if bad:
        raise ValueError(f"unknown expert style field(s) {bad}; known: {sorted(known)}")
    return ExpertStyle(**{k: float(v) for k, v in fields_.items()})


def run_suite(
    suite: str | Sequence[Case],
    sources: Iterable[str] = DEFAULT_SOURCES,
    model: str | None = None,
    seed: int = 0,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    gait: str | None = None,
    sim: dict | None = None,
    cases: str | None = None,
    expert_style: dict | None = None,
    smoother_scale: float = 1.0,
) -> dict:
    """Run every case of ``suite`` for every source in the simulator; returns the results.

    ``suite``: a name (``paper`` | ``random`` | ``tiny``) or a list of :class:`Case`;
    ``sources``: from :data:`SOURCES`; ``model``: learned-filter model name or path
    (default ``"default"``); ``seed``: for the random suite; ``workers``: processes
    (default: all cores; 1 runs in this process); ``progress(done, total)``: called after
    each run; ``gait``: gait library (default ``DEFAULT_GAIT``); ``sim``: keyword
    arguments for :class:`~quadteleop.sim.PybulletBackend` (``friction``,
    ``torque_limit``, ``kp``, ``kd``; default: the simulator's own values); ``cases``:
    a regular expression, keep only the cases whose name it matches; ``expert_style``:
    fields of :class:`~quadteleop.demos.ExpertStyle` that replace the scripted expert's
    defaults when the suite is built by name (a study of the expert itself);
    ``smoother_scale``: multiplies the smoother's rate limits.

    The result is a JSON-able dict (except the per-tick ``series`` of each run, numpy-free
    lists too): ``{"meta": ..., "references": [...], "runs": [{"case", "source",
    "metrics", "series"}...]}``.
    """
    from quadteleop.gait.controller import DEFAULT_GAIT

    suite_name = suite if isinstance(suite, str) else "custom"
    pattern = cases
    style = expert_style_from(expert_style) if expert_style else None
    cases = get_suite(suite, seed, style) if isinstance(suite, str) else list(suite)
    if pattern:
        import re

        cases = [c for c in cases if re.search(pattern, c.name)]
        if not cases:
            raise ValueError(f"no case of the suite matches {pattern!r}")
    sources = list(sources)
    for s in sources:
        if s not in SOURCES:
            raise ValueError(f"unknown source {s!r}; choose from {', '.join(SOURCES)}")
    if "expert" in sources and any(c.expert is None for c in cases):
        raise ValueError("the expert source needs cases with an expert series")
    from quadteleop.sim.backend import check_options

    check_options(**(sim or {}))  # fail here, not in a pool worker's initializer
    if "smoother" in sources:  # fail early on a bad scale
        make_filter("smoother", smoother_scale=smoother_scale)
    filt_card = None
    if "learned" in sources:  # fail early, in this process, if the model is missing or broken
        f = make_filter("learned", model)
        card = getattr(f, "card", None) or {}
        filt_card = {
            "model": model or "default",
            "arch": getattr(f, "arch", None),
            "date": card.get("date"),
            "epochs_run": card.get("epochs_run"),
            "best_epoch": card.get("best_epoch"),
        }
        del f
    refs = {}
    for c in cases:
        if c.target != (0.0, 0.0):
            refs.setdefault(_ref_key(*c.target), c.target)
    jobs: list[tuple] = [("ref", v, r) for v, r in refs.values()]
    jobs += [("run", c, s) for c in cases for s in sources]
    total = len(jobs)
    workers = workers or default_workers()
    outs: list[dict] = []
    wall0 = time.perf_counter()
    if workers == 1:
        _init_worker(gait, model, sim, smoother_scale)
        try:
            for k, job in enumerate(jobs):
                outs.append(_run_job(job))
                if progress:
                    progress(k + 1, total)
        finally:
            _worker["backend"].close()
            _worker.clear()
    else:
        ctx = mp.get_context("fork")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(gait, model, sim, smoother_scale)) as pool:
            for k, res in enumerate(pool.imap(_run_job, jobs, chunksize=1)):
                outs.append(res)
                if progress:
                    progress(k + 1, total)
    wall = time.perf_counter() - wall0
    n_ref = len(refs)
    references = outs[:n_ref]
    ref_by_key = {_ref_key(x["v"], x["r"]): x for x in references}
    runs = []
    from .suites import DT_S

    for (_, case, source), ser in zip(jobs[n_ref:], outs[n_ref:], strict=True):
        info = case.to_dict()
        ref = ref_by_key.get(_ref_key(*case.target))
        if ref is None:  # halt: target is rest
            ref = {"forward_speed": 0.0, "yaw_rate": 0.0}
        metrics = run_metrics(ser, info, ref, DT_S)
        metrics["wall_s"] = ser.pop("wall_s")
        runs.append({"case": info, "source": source, "metrics": metrics, "series": ser})
    meta = {
        "suite": suite_name,
        "seed": seed,
        "sources": sources,
        "source_notes": {s: SOURCE_NOTES[s] for s in sources},
        "gait": gait or DEFAULT_GAIT,
        "sim": dict(sim or {}),
        "case_filter": pattern,
        "expert_style": style.to_dict() if style is not None else None,
        "smoother_scale": smoother_scale,
        "filter": filt_card,
        "workers": workers,
        "cases": len(cases),
        "runs": len(runs),
        "wall_s": wall,
        "dt_s": DT_S,
    }
    return {"meta": meta, "references": references, "runs": runs}
