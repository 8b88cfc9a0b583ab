"""Model versions: uploads validated (corrupt, truncated, wrong architecture, oversized), the
active version persisted, the shipped default read-only."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
import torch

from quadteleop.app.registry import (
    MAX_UPLOAD_BYTES,
    ModelRejected,
    Registry,
    VersionNotFound,
    validate_model_file,
)
from quadteleop.app.settings import MODELS_DIR
from quadteleop.filter.model_io import save_model
from quadteleop.filter.networks import build_network, full_config

DEFAULT = MODELS_DIR / "filter" / "default.pt"


@pytest.fixture()
def reg(tmp_path: Path) -> Registry:
    return Registry(tmp_path / "models", DEFAULT)


def _blob(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _wrong_arch(tmp_path: Path) -> bytes:
    """A proposed network of another size, saved as if it had the default's config."""
    net = build_network("proposed", **full_config("proposed", channels=8))
    p = save_model(net, "proposed", full_config("proposed"), {"window": 250}, tmp_path / "w.pt")
    return p.read_bytes()


def test_default_is_listed_active_and_read_only(reg: Registry) -> None:
    (only,) = reg.versions()
    assert only["version"] == "default" and only["active"] and only["read_only"]
    assert reg.path("default") == DEFAULT
    assert reg.get("default")["model_card"]["arch"] == "proposed"


def test_a_valid_upload_becomes_a_version_and_can_be_activated(reg: Registry,
                                                               tmp_path: Path) -> None:
    card = reg.upload(DEFAULT.read_bytes(), label="copy ../of\x00 default")
    assert card["version"] == "v1" and card["source"] == "upload"
    assert card["label"] == "copy ../of default" and not card["active"]
    assert (tmp_path / "models" / "v1.pt").read_bytes() == DEFAULT.read_bytes()
    reg.set_active("v1")
    assert Registry(tmp_path / "models", DEFAULT).active == "v1"  # persisted
    assert json.loads((tmp_path / "models" / "active.json").read_text())["version"] == "v1"
    assert reg.upload(DEFAULT.read_bytes())["version"] == "v2"
    assert [v["version"] for v in reg.versions()] == ["default", "v1", "v2"]
    reg.set_active("default")  # a rollback
    assert reg.active == "default"


@pytest.mark.parametrize("kind", ["corrupt", "truncated", "not_ours", "wrong_arch",
                                  "unknown_arch", "wrong_window", "empty"])
def test_bad_uploads_are_refused_and_nothing_changes(reg: Registry, tmp_path: Path,
                                                     kind: str) -> None:
    reg.set_active("default")
    good = DEFAULT.read_bytes()
    blob = torch.load(DEFAULT, weights_only=True)
    data = {
        "corrupt": b"\x89not a model at all" * 500,
        "truncated": good[: len(good) // 2],
        "not_ours": _blob({"state_dict": {}}),
        "wrong_arch": _wrong_arch(tmp_path),
        "unknown_arch": _blob({**blob, "arch": "transformer"}),
        "wrong_window": _blob({**blob, "card": {**blob["card"], "window": 100}}),
        "empty": b"",
    }[kind]
    with pytest.raises(ModelRejected) as err:
        reg.upload(data)
    assert err.value.status == 422 and str(err.value)
    assert str(tmp_path) not in str(err.value)  # no server path in the message
    assert [v["version"] for v in reg.versions()] == ["default"]
    assert reg.active == "default"
    assert list((tmp_path / "models" / ".tmp").iterdir()) == []


def test_oversized_upload_is_refused_before_it_is_written(reg: Registry, tmp_path: Path) -> None:
    with pytest.raises(ModelRejected) as err:
        reg.upload(b"\0" * (MAX_UPLOAD_BYTES + 1))
    assert err.value.status == 413
    assert list((tmp_path / "models").rglob("*.pt")) == []


def test_unknown_and_unsafe_versions(reg: Registry, tmp_path: Path) -> None:
    (tmp_path / "x.pt").write_bytes(DEFAULT.read_bytes())
    for bad in ["v1", "../x", "v1/../../x", "v0", "V1", "v1\x00", "a" * 300]:
        with pytest.raises(VersionNotFound):
            reg.path(bad)
        with pytest.raises(VersionNotFound):
            reg.set_active(bad)
    assert reg.active == "default"


def test_a_broken_active_file_falls_back_to_default(reg: Registry, tmp_path: Path) -> None:
    (tmp_path / "models" / "active.json").write_text('{"version": "v9"}')
    assert reg.active == "default"
    (tmp_path / "models" / "active.json").write_text("{not json")
    assert reg.active == "default"


def test_validate_reports_the_architecture(tmp_path: Path) -> None:
    info = validate_model_file(DEFAULT)
    assert info["arch"] == "proposed" and info["card"]["window"] == 250
