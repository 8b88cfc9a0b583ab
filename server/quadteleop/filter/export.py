"""Export a filter network to ONNX and run it with onnxruntime.

The graph takes ``window`` (B, 2, 250) float32 and returns ``y`` (B, 2) -- the
network's (v, r) before clamping -- and, for the proposed architecture, ``w``
(B, 2, 64), the softmax weights over the bank (used by the streaming filter,
which keeps the bank itself as float64 running sums). Opset 17, exported with
the TorchScript exporter (``dynamo=False``), so ``onnxscript`` is not needed.

Example::

    >>> export_onnx("models/filter/default.pt", "models/filter/default.onnx")
"""

from __future__ import annotations

import io
import json
from pathlib import Path

OPSET = 17


def _wrapper(net, arch: str):
    import torch

    class _Graph(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = net

        def forward(self, window):
            if arch == "proposed":
                w = self.net.weights(window)
                y = (w * self.net.bank(window)).sum(dim=-1)
                return y, w
            return self.net(window)

    return _Graph().eval()


def onnx_bytes(net, arch: str, card: dict | None = None) -> bytes:
    """Serialise a network to an ONNX model (bytes)."""
    import warnings

    import onnx
    import torch

    from .bank import WINDOW

    g = _wrapper(net, arch)
    buf = io.BytesIO()
    outputs = ["y", "w"] if arch == "proposed" else ["y"]
    dyn = {"window": {0: "batch"}, **{o: {0: "batch"} for o in outputs}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            g,
            (torch.zeros(1, 2, WINDOW),),
            buf,
            input_names=["window"],
            output_names=outputs,
            opset_version=OPSET,
            dynamic_axes=dyn,
            dynamo=False,
        )
    model = onnx.load_from_string(buf.getvalue())
    meta = {"format": "quadteleop-filter-onnx", "arch": arch, "card": json.dumps(card or {})}
    for k, v in meta.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    return model.SerializeToString()


def export_onnx(model: str | Path, out: str | Path) -> Path:
    """Export a ``.pt`` model file to ONNX at ``out`` (with the card in its metadata)."""
    from .model_io import load_model

    net, arch, _config, card = load_model(model)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(onnx_bytes(net, arch, card))
    return out


class OnnxRunner:
    """A single-threaded onnxruntime session for a filter graph."""

    def __init__(self, model: str | Path | bytes) -> None:
        import onnxruntime as ort

        from .model_io import ModelFileError

        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        src = model if isinstance(model, bytes) else str(model)
        if not isinstance(model, bytes) and not Path(model).is_file():
            raise FileNotFoundError(f"no such ONNX model: {model}")
        try:
            self.session = ort.InferenceSession(src, so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelFileError(
                f"{model if not isinstance(model, bytes) else 'ONNX bytes'}: "
                f"not a loadable ONNX filter ({str(exc).splitlines()[0]})"
            ) from None
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get("format") != "quadteleop-filter-onnx":
            raise ModelFileError(
                f"{model if not isinstance(model, bytes) else 'ONNX bytes'}: "
                "not a quadteleop filter (missing metadata)"
            )
        self.arch = meta.get("arch", "")
        self.card = json.loads(meta.get("card", "{}"))
        self.outputs = [o.name for o in self.session.get_outputs()]

    def run(self, window, output: str = "y"):
        """Run on ``window`` (B, 2, 250) float32; returns the named output."""
        return self.session.run([output], {"window": window})[0]
