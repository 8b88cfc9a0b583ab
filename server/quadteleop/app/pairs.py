"""Pairs: a novice take and an expert take of one manoeuvre, aligned sample by sample.

Alignment (the pair's time axis is the novice's):

* **guided takes** (both have a cue): the samples of "go" are put together. The cue is the
  server's own time of "go", stored in each take, so nothing is guessed.
* **free takes** (at least one has no cue): each take's *movement onset*, the first sample
  where the raw input departs from its first sample by more than :data:`ONSET_THRESHOLD`
  (0.1 in normalised units, on v or r), is put together. A take that never moves that far
  is refused unless ``offset_s`` is given, and then the takes' starts are aligned.
* ``offset_s`` (s, optional, both kinds) is added on top: a positive offset delays the
  expert against the novice (novice sample ``i`` is paired with expert sample
  ``i + (anchor_e - anchor_n) - offset_s / 0.005``).

Trim and pad: the pair starts where both takes have samples (the earlier part of the longer
pre-roll is trimmed). At the end, where one take stops before the other, the shorter is
padded by holding its last command for up to :data:`PAD_MAX_S` (1 s); the rest of the longer
one is trimmed. A pair shorter than :data:`MIN_PAIR_S` (1 s) is refused.

Files: ``<data>/pairs/<id>.csv`` in the project's pair format
(``t,novice_v,novice_r,expert_v,expert_r``) with its side-car ``<id>.csv.json`` (the
library's fields plus the takes, the alignment and the offset).

Example::

    >>> pairs = PairStore(data / "pairs", takes)
    >>> meta = pairs.create(novice_id, expert_id)          # aligned by cue or onset
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from quadteleop.demos.formats import DT_S, SAMPLE_RATE_HZ, Pair, write_pair_csv
from quadteleop.fileio import atomic_write_json

from .takes import TakeStore
from .teach_io import child, is_id, new_id, now_iso

#: movement onset: first sample whose |input - first input| exceeds this (normalised)
ONSET_THRESHOLD = 0.1
#: longest hold of the shorter take's last command at the end of a pair (s)
PAD_MAX_S = 1.0
#: shortest pair kept (s)
MIN_PAIR_S = 1.0


class PairError(ValueError):
    """A pair that cannot be made; ``status`` is the HTTP status to answer with."""

    def __init__(self, message: str, status: int = 422) -> None:
        super().__init__(message)
        self.status = status


class PairNotFound(KeyError):
    """No pair with that id."""


def onset_index(cmd: np.ndarray, threshold: float = ONSET_THRESHOLD) -> int | None:
    """First sample where (v, r) departs from the first sample by more than ``threshold``."""
    if cmd.shape[0] == 0:
        return None
    dev = np.max(np.abs(cmd - cmd[:1]), axis=1)
    hits = np.flatnonzero(dev > threshold)
    return int(hits[0]) if hits.size else None


def align(nov: np.ndarray, exp: np.ndarray, anchor_n: int, anchor_e: int,
          offset_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, dict]:
    """Align two (N, 2) command series on their anchors; returns (novice, expert, info).

    See the module docstring for the trim and pad rule.
    """
    k = int(round(offset_s / DT_S))
    d = anchor_e - anchor_n - k  # novice i <-> expert i + d
    n_n, n_e = nov.shape[0], exp.shape[0]
    i0 = max(0, -d)
    common_end = min(n_n, n_e - d)
    pad = int(round(PAD_MAX_S / DT_S))
    i1 = min(max(n_n, n_e - d), common_end + pad)
    if i1 - i0 < int(round(MIN_PAIR_S / DT_S)):
        raise PairError(
            f"the aligned takes overlap for {max(0, i1 - i0) * DT_S:.2f} s; a pair needs at "
            f"least {MIN_PAIR_S} s (check offset_s and the takes' lengths)")
    idx = np.arange(i0, i1)
    nov_seg = nov[np.clip(idx, 0, n_n - 1)]
    exp_seg = exp[np.clip(idx + d, 0, n_e - 1)]
    info = {"shift_samples": int(d), "offset_s": float(offset_s),
            "novice_first_sample": int(i0), "expert_first_sample": int(i0 + d),
            "samples": int(i1 - i0),
            "novice_padded_samples": int(max(0, i1 - n_n)),
            "expert_padded_samples": int(max(0, i1 - (n_e - d)))}
    return nov_seg, exp_seg, info


class PairStore:
    """Pairs under ``root`` (``<data>/pairs``), made from the takes of ``takes``."""

    def __init__(self, root: Path, takes: TakeStore) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.takes = takes

    def create(self, novice: str, expert: str, offset_s: float | None = None,
               force: bool = False) -> dict:
        """Pair two takes (ids); raises :class:`PairError` or ``TakeNotFound``."""
        mn, me = self.takes.get(novice), self.takes.get(expert)
        if mn["role"] != "novice" or me["role"] != "expert":
            raise PairError(f"a pair needs a novice take and an expert take; got {mn['role']} "
                            f"({novice}) and {me['role']} ({expert})")
        man_n, man_e = mn.get("manoeuvre") or "", me.get("manoeuvre") or ""
        if man_n != man_e and not force:
            raise PairError(f"the takes are of different manoeuvres ({man_n!r} and {man_e!r}); "
                            "send force: true to pair them anyway", status=409)
        cn, ce = self.takes.commands(novice), self.takes.commands(expert)
        if cn.shape[0] == 0 or ce.shape[0] == 0:
            raise PairError("a take without samples cannot be paired")
        cue_n, cue_e = mn.get("cue") or {}, me.get("cue") or {}
        if "index" in cue_n and "index" in cue_e:
            method, a_n, a_e = "cue", int(cue_n["index"]), int(cue_e["index"])
        else:
            o_n, o_e = onset_index(cn), onset_index(ce)
            if o_n is not None and o_e is not None:
                method, a_n, a_e = "onset", o_n, o_e
            elif offset_s is not None:
                method, a_n, a_e = "start", 0, 0
            else:
                which = novice if o_n is None else expert
                raise PairError(f"take {which} never moves by more than {ONSET_THRESHOLD} "
                                "(no movement onset): give offset_s to align the starts")
        nov, exp, info = align(cn, ce, a_n, a_e, offset_s or 0.0)
        manoeuvre = man_n if man_n == man_e else f"{man_n}+{man_e}"
        pair = Pair.from_arrays(nov, exp, manoeuvre=manoeuvre or "unknown", source="human")
        pid = new_id("p")
        meta = {"id": pid, "manoeuvre": pair.manoeuvre, "source": "human", "created": now_iso(),
                "sample_rate_hz": SAMPLE_RATE_HZ, "samples": len(pair),
                "duration_s": round(len(pair) * DT_S, 3), "novice": novice, "expert": expert,
                "novice_label": mn.get("label"), "expert_label": me.get("label"),
                "forced": bool(force and man_n != man_e),
                "alignment": {"method": method, "novice_anchor_sample": a_n,
                              "expert_anchor_sample": a_e, "onset_threshold": ONSET_THRESHOLD,
                              "pad_max_s": PAD_MAX_S, **info}}
        tmp = self.root / f".tmp-{pid}.csv"
        write_pair_csv(pair, tmp, sidecar=False)
        atomic_write_json(child(self.root, pid + ".csv.json"), meta)
        os.replace(tmp, child(self.root, pid + ".csv"))
        return meta

    def _path(self, pair_id: str) -> Path:
        if not is_id(pair_id, "p"):
            raise PairNotFound(pair_id)
        p = child(self.root, pair_id + ".csv")
        if not p.is_file():
            raise PairNotFound(pair_id)
        return p

    def list(self) -> list[dict]:
        out = []
        for p in sorted(self.root.glob("p-*.csv")):
            if is_id(p.stem, "p"):
                out.append(self._meta(p))
        return out

    def _meta(self, p: Path) -> dict:
        try:
            meta = json.loads(Path(str(p) + ".json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            meta = {"manoeuvre": "unknown", "source": "human"}
        return {**meta, "id": p.stem}  # the file's name is the id, whatever the side-car says

    def get(self, pair_id: str) -> dict:
        return self._meta(self._path(pair_id))

    def csv_path(self, pair_id: str) -> Path:
        return self._path(pair_id)

    def delete(self, pair_id: str) -> None:
        p = self._path(pair_id)
        Path(str(p) + ".json").unlink(missing_ok=True)
        p.unlink()

    def select(self, ids: list[str] | str) -> list[tuple[str, Path]]:
        """(id, file) of the pairs named (or ``"all"``), in the order given."""
        if ids == "all":
            return [(m["id"], self._path(m["id"])) for m in self.list()]
        return [(i, self._path(i)) for i in ids]
