"""Model versions: the shipped default, trained versions and uploads, and which one is active.

Layout under ``<data>/models/``::

    v1.pt, v1.pt.json     a version: the model file and its card (see below)
    v2.pt, v2.pt.json     … versions are numbered in order and never overwritten
    active.json           {"version": "v2", "activated": ISO time}
    .tmp/                 files being written (a job's model, an upload); never listed

The shipped ``models/filter/default.pt`` is version ``default`` (read-only). A rollback is
an activation of an older version.

A version's card is the training card of :func:`quadteleop.filter.train.train_filter` (or
the uploaded file's own card under ``"model_card"``) with the registry's fields: ``version``,
``source`` (``trained`` | ``upload``), ``created``, ``parent`` (the active version when the
job started), ``pairs`` (ids used), ``held_out``, ``epochs_run``, ``losses``,
``val_mse {new, active}`` on the held-out pairs and ``tiny_suite {falls, peak_roll_rad,
peak_pitch_rad}``.

Every model is validated before it is listed (:func:`validate_model_file`): it loads with
``load_model``, its window is the filter's 250 samples, and one ``StreamingFilter`` step on a
finite input gives a finite output in [-1, 1]. Uploads are also size-limited
(:data:`MAX_UPLOAD_BYTES`).

Example::

    >>> reg = Registry(data / "models", MODELS_DIR / "filter" / "default.pt")
    >>> reg.upload(Path("my.pt").read_bytes(), label="from the lab")["version"]
    'v1'
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import secrets
import shutil
import threading
from pathlib import Path

from quadteleop.fileio import atomic_write_json

from .teach_io import child, now_iso, sanitise_label

#: largest model upload (bytes); the shipped default is 0.38 MB
MAX_UPLOAD_BYTES = 4 * 1024 * 1024
DEFAULT_VERSION = "default"
_VERSION_RE = re.compile(r"^v([1-9]\d{0,5})$")


class ModelRejected(ValueError):
    """A model file the registry refuses; ``status`` is the HTTP status to answer with."""

    def __init__(self, message: str, status: int = 422) -> None:
        super().__init__(message)
        self.status = status


class VersionNotFound(KeyError):
    """No model version of that name."""


def validate_model_file(path: Path) -> dict:
    """Check that ``path`` is a usable filter model; returns ``{arch, config, card}``.

    Raises :class:`ModelRejected` naming the problem (corrupt, truncated, wrong architecture
    or window, non-finite output).
    """
    import numpy as np

    from quadteleop.filter import WINDOW, StreamingFilter
    from quadteleop.filter.model_io import ModelFileError, load_model

    try:
        _net, arch, config, card = load_model(path)
    except ModelFileError as exc:
        raise ModelRejected(str(exc).replace(str(path), "the model")) from None
    window = card.get("window", WINDOW) if isinstance(card, dict) else WINDOW
    if window != WINDOW:
        raise ModelRejected(f"the model's window is {window} samples; the filter needs {WINDOW}")
    try:
        filt = StreamingFilter.from_file(path)
        outs = [filt.step(0.0, 0.0), filt.step(1.0, -1.0), filt.step(0.3, 0.6)]
    except Exception as exc:  # an export or inference failure of a file that loaded
        raise ModelRejected(f"the model does not run as a streaming filter "
                            f"({type(exc).__name__}: {str(exc)[:160]})") from None
    flat = np.asarray(outs, dtype=float)
    if not (np.all(np.isfinite(flat)) and np.all(np.abs(flat) <= 1.0)):
        raise ModelRejected("the model gives non-finite outputs on a finite input")
    return {"arch": arch, "config": config, "card": card if isinstance(card, dict) else {}}


class Registry:
    """Model versions under ``root`` (``<data>/models``); ``default_path``: the shipped model."""

    def __init__(self, root: Path, default_path: Path) -> None:
        self.root = Path(root)
        self.tmp = self.root / ".tmp"
        self.tmp.mkdir(parents=True, exist_ok=True)
        self.default_path = Path(default_path)
        self._lock = threading.Lock()

    def clean_tmp(self) -> None:
        """Remove what a killed job or upload left half-written (at start-up)."""
        for p in self.tmp.iterdir():
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)

    def tmp_path(self, stem: str) -> Path:
        """A fresh temporary model path (inside ``.tmp``)."""
        return self.tmp / f"{stem}-{secrets.token_hex(4)}.pt"

    # -- versions ----------------------------------------------------------------------------
    def path(self, version: str) -> Path:
        """The model file of a version; :class:`VersionNotFound` if there is none."""
        if version == DEFAULT_VERSION:
            return self.default_path
        if not isinstance(version, str) or not _VERSION_RE.fullmatch(version):
            raise VersionNotFound(version)
        p = child(self.root, version + ".pt")
        if not p.is_file():
            raise VersionNotFound(version)
        return p

    def _numbers(self) -> list[int]:
        out = []
        for p in self.root.glob("v*.pt"):
            m = _VERSION_RE.fullmatch(p.stem)
            if m and Path(str(p) + ".json").is_file():
                out.append(int(m.group(1)))
        return sorted(out)

    def card(self, version: str) -> dict:
        p = Path(str(self.path(version)) + ".json")
        try:
            card = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            card = {}
        if version == DEFAULT_VERSION:
            card = {"version": DEFAULT_VERSION, "source": "shipped", "read_only": True,
                    "parent": None, "created": card.get("date"), "model_card": card,
                    "epochs_run": card.get("epochs_run"),
                    "losses": {"best_val": (card.get("losses") or {}).get("best_val")}}
        return card

    def get(self, version: str) -> dict:
        """A version's card, with ``active`` and ``read_only``."""
        card = dict(self.card(version))
        card.update(version=version, active=version == self.active,
                    read_only=version == DEFAULT_VERSION)
        return card

    def versions(self) -> list[dict]:
        """Every version, ``default`` first, then in the order they were made (short form)."""
        out = []
        for v in [DEFAULT_VERSION, *(f"v{n}" for n in self._numbers())]:
            c = self.get(v)
            out.append({k: c.get(k) for k in (
                "version", "source", "label", "created", "parent", "active", "read_only",
                "epochs_run", "val_mse", "tiny_suite", "pairs")})
        return out

    # -- the active version ------------------------------------------------------------------
    @property
    def active(self) -> str:
        """The active version (``default`` if none was chosen or its file has gone)."""
        try:
            v = json.loads((self.root / "active.json").read_text(encoding="utf-8"))["version"]
            self.path(v)
            return v
        except (OSError, ValueError, KeyError, TypeError, VersionNotFound):
            return DEFAULT_VERSION

    def set_active(self, version: str) -> None:
        self.path(version)
        atomic_write_json(self.root / "active.json", {"version": version,
                                                      "activated": now_iso()})

    # -- adding versions ---------------------------------------------------------------------
    def commit(self, tmp_model: Path, card: dict) -> str:
        """Move a validated temporary model into place as the next version; returns it."""
        with self._lock:
            nums = self._numbers()
            version = f"v{(nums[-1] if nums else 0) + 1}"
            dst = child(self.root, version + ".pt")
            card = {**card, "version": version}
            atomic_write_json(Path(str(dst) + ".json.tmp"), card)
            os.replace(tmp_model, dst)
            os.replace(Path(str(dst) + ".json.tmp"), Path(str(dst) + ".json"))
            Path(str(tmp_model) + ".json").unlink(missing_ok=True)
        return version

    def upload(self, data: bytes, label: str = "") -> dict:
        """Validate an uploaded model file (bytes) and add it as a version; returns its card."""
        if len(data) > MAX_UPLOAD_BYTES:
            raise ModelRejected(f"the upload is {len(data)} bytes; at most {MAX_UPLOAD_BYTES} "
                                "bytes are accepted", status=413)
        if not data:
            raise ModelRejected("the upload is empty: send the .pt file as the request body")
        label = sanitise_label(label)
        tmp = self.tmp_path("upload")
        tmp.write_bytes(data)
        try:
            info = validate_model_file(tmp)
            card = {"source": "upload", "label": label, "created": now_iso(),
                    "parent": None, "sha256": hashlib.sha256(data).hexdigest()[:16],
                    "bytes": len(data), "arch": info["arch"],
                    "epochs_run": info["card"].get("epochs_run"),
                    "losses": info["card"].get("losses"), "model_card": info["card"]}
            card = json.loads(json.dumps(card, default=str, allow_nan=True))
            version = self.commit(tmp, _finite(card))
        finally:
            tmp.unlink(missing_ok=True)
        return self.get(version)


def _finite(x):
    """``x`` with NaN/inf replaced by None (cards are JSON)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x
