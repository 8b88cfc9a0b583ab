"""The networks: convex combination of the bank, equivariance, model files, ONNX."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from quadteleop.filter.bank import WINDOW, bank_outputs
from quadteleop.filter.export import OnnxRunner, export_onnx
from quadteleop.filter.model_io import ModelFileError, load_model, save_model
from quadteleop.filter.networks import ARCHS, build_network

torch.set_num_threads(1)  # tests share 2 cores with other jobs


def _windows(n=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(n, 2, WINDOW, generator=g) * 2 - 1


def test_output_is_a_convex_combination_of_the_bank():
    torch.manual_seed(0)
    net = build_network("proposed").eval()
    x = _windows()
    with torch.no_grad():
        w = net.weights(x)
        y = net(x)
    assert torch.all(w >= 0)
    np.testing.assert_allclose(w.sum(-1).numpy(), 1.0, atol=1e-6)
    bank = bank_outputs(x.double().numpy())  # (B, 2, 64)
    np.testing.assert_allclose(y.numpy(), (w.double().numpy() * bank).sum(-1), atol=1e-6)
    assert np.all(y.numpy() <= bank.max(-1) + 1e-6) and np.all(y.numpy() >= bank.min(-1) - 1e-6)


def test_proposed_is_sign_equivariant_per_channel():
    torch.manual_seed(1)
    net = build_network("proposed").eval()
    x = _windows(8)
    k = torch.tensor([-1.0, 1.0, 1.0, -1.0]).view(2, 2, 1)  # mirror v, or r
    with torch.no_grad():
        for kk in k:
            kk = kk.view(1, 2, 1)
            np.testing.assert_allclose(
                net(x * kk).numpy(), (net(x) * kk[:, :, 0]).numpy(), atol=1e-6
            )


def test_proposed_shape_only_variant_is_scale_equivariant():
    torch.manual_seed(1)
    net = build_network("proposed", raw_input=False).eval()
    x = _windows(8)
    k = torch.tensor([-0.5, 0.7]).view(1, 2, 1)
    with torch.no_grad():
        np.testing.assert_allclose(net(x * k).numpy(), (net(x) * k[:, :, 0]).numpy(), atol=1e-6)


@pytest.mark.parametrize("arch", ARCHS)
def test_every_arch_maps_windows_to_commands(arch):
    net = build_network(arch).eval()
    with torch.no_grad():
        assert net(_windows(4)).shape == (4, 2)


@pytest.mark.parametrize("arch", ["proposed", "cnn", "linear"])
def test_onnx_equals_torch(tmp_path, arch):
    torch.manual_seed(2)
    net = build_network(arch).eval()
    pt = save_model(net, arch, {}, {"note": "test"}, tmp_path / "m.pt")
    onnx_path = export_onnx(pt, tmp_path / "m.onnx")
    run = OnnxRunner(onnx_path)
    assert run.arch == arch and run.card == {"note": "test"}
    x = _windows(16, seed=3)
    with torch.no_grad():
        ref = net(x).numpy()
    np.testing.assert_allclose(run.run(x.numpy(), "y"), ref, atol=1e-5)


def test_model_roundtrip(tmp_path):
    net = build_network("proposed", channels=16)
    save_model(net, "proposed", {"channels": 16}, {"a": 1}, tmp_path / "m.pt")
    assert (tmp_path / "m.pt.json").is_file()
    back, arch, cfg, card = load_model(tmp_path / "m.pt")
    assert arch == "proposed" and cfg == {"channels": 16} and card == {"a": 1}
    assert not back.training


def test_corrupt_model_file_gives_clear_error(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"this is not a model")
    with pytest.raises(ModelFileError, match="not a readable quadteleop filter model"):
        load_model(bad)
    torch.save({"hello": 1}, tmp_path / "other.pt")
    with pytest.raises(ModelFileError, match="format tag"):
        load_model(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError):
        load_model(tmp_path / "missing.pt")


def test_incompatible_model_file_gives_clear_error(tmp_path):
    net = build_network("proposed", channels=16)
    p = save_model(net, "proposed", {"channels": 32}, {}, tmp_path / "m.pt")  # config lies
    with pytest.raises(ModelFileError, match="do not match"):
        load_model(p)
    blob = torch.load(p, weights_only=True)
    blob["format_version"] = 99
    torch.save(blob, p)
    with pytest.raises(ModelFileError, match="version 99"):
        load_model(p)
    bad_onnx = tmp_path / "x.onnx"
    bad_onnx.write_bytes(b"junk")
    with pytest.raises(ModelFileError, match="ONNX"):
        OnnxRunner(bad_onnx)
