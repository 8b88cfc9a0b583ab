"""Saving and loading filter models (``.pt``) and their JSON cards.

A model file is a ``torch.save`` dict::

    {"format": "quadteleop-filter", "format_version": 1, "arch": "proposed",
     "config": {...constructor kwargs...}, "state_dict": {...}, "card": {...}}

loaded with ``weights_only=True``. The card is also written next to the model
as ``<model>.json``. Any other file gives a :class:`ModelFileError` naming the
problem.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

FORMAT = "quadteleop-filter"
FORMAT_VERSION = 1


class ModelFileError(ValueError):
    """A model file is missing, corrupt or incompatible with this version."""


def save_model(model, arch: str, config: dict, card: dict, path: str | Path) -> Path:
    """Write the model file and its JSON card (``<path>.json``)."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "arch": arch,
        "config": dict(config),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "card": json.loads(json.dumps(card)),
    }
    torch.save(blob, path)
    card_path(path).write_text(json.dumps(card, indent=2) + "\n")
    return path


def card_path(path: str | Path) -> Path:
    """Where the JSON card of a model file lives."""
    p = Path(path)
    return p.with_suffix(p.suffix + ".json") if p.suffix != ".json" else p


def load_model(path: str | Path):
    """Load a model file -> (network in eval mode, arch, config, card)."""
    import torch

    from .networks import ARCHS, build_network

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such filter model: {path}")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip; a cut-off file has no directory
        raise ModelFileError(
            f"{path}: not a readable quadteleop filter model (not a torch archive: the file is "
            "corrupt, truncated or of another kind)"
        )
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch.load raises many types on a corrupt file
        raise ModelFileError(
            f"{path}: not a readable quadteleop filter model ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not a quadteleop filter model (missing format tag)")
    ver = blob.get("format_version")
    if ver != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: model format version {ver} is not supported (expected {FORMAT_VERSION})"
        )
    arch = blob.get("arch")
    if arch not in ARCHS:
        raise ModelFileError(f"{path}: unknown architecture {arch!r}")
    config = blob.get("config") or {}
    try:
        net = build_network(arch, **config)
        net.load_state_dict(blob["state_dict"], strict=True)
    except (TypeError, KeyError, RuntimeError) as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        raise ModelFileError(
            f"{path}: weights do not match architecture {arch!r}: {' '.join(lines[:2])[:300]}"
        ) from None
    net.eval()
    return net, arch, config, blob.get("card") or {}
