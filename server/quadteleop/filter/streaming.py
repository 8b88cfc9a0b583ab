"""Streaming inference: one (v̂, r̂) in, one (v, r) out, every 5 ms.

:class:`StreamingFilter` keeps the last 250 samples in a ring buffer and the
filter bank as float64 running sums (O(1) per bank output per step). Each step
runs the selector network on the current window (onnxruntime, single thread, by
default; eager torch as an option) and returns the softmax-weighted sum of the
bank. Its output equals the network run on the full window within 1e-6.

Start-up: after construction or ``reset()``, the first command fills the whole
window, i.e. the filter behaves as if that command had been held for 1.25 s.
Outputs are clamped to [-1, 1]; a non-finite input raises ``ValueError``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .bank import WINDOW, IncrementalBank


class StreamingFilter:
    """A learned command filter over a stream of commands.

    Example::

        >>> f = StreamingFilter.from_file("models/filter/default.pt")
        >>> v, r = f.step(1.0, 0.5)
        >>> f.reset()
    """

    def __init__(
        self,
        arch: str,
        torch_net=None,
        onnx_runner=None,
        backend: str = "onnx",
        card: dict | None = None,
    ) -> None:
        if backend not in ("onnx", "torch"):
            raise ValueError("backend must be 'onnx' or 'torch'")
        if backend == "torch" and torch_net is None:
            raise ValueError("the torch backend needs a .pt model")
        if backend == "onnx" and onnx_runner is None:
            raise ValueError("the onnx backend needs an ONNX model")
        self.arch = arch
        self.backend = backend
        self.card = card or {}
        self._net = torch_net
        self._onnx = onnx_runner
        self._bank = IncrementalBank(2)
        self._win = np.zeros((1, 2, WINDOW), dtype=np.float32)
        self._x = np.zeros(2, dtype=np.float64)
        self._linear = None
        if arch == "linear" and torch_net is not None:
            w = torch_net.linear.weight.detach().double().numpy().reshape(2, 2, WINDOW)
            self._linear = (w, torch_net.linear.bias.detach().double().numpy())
        if backend == "torch":
            import torch

            self._torch = torch
            self._twin = torch.from_numpy(self._win)  # shares memory with self._win

    @classmethod
    def from_file(cls, path: str | Path, backend: str = "auto") -> StreamingFilter:
        """Load a ``.pt`` model (exported to ONNX in memory for ``backend='auto'|'onnx'``)
        or an ``.onnx`` export (onnxruntime only)."""
        from .export import OnnxRunner, onnx_bytes

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no such filter model: {path}")
        if path.suffix == ".onnx":
            if backend == "torch":
                raise ValueError("an .onnx model runs with the onnx backend only")
            run = OnnxRunner(path)
            return cls(run.arch, None, run, "onnx", run.card)
        from .model_io import load_model

        net, arch, _cfg, card = load_model(path)
        if backend in ("auto", "onnx"):
            return cls(arch, net, OnnxRunner(onnx_bytes(net, arch, card)), "onnx", card)
        return cls(arch, net, None, backend, card)

    def reset(self) -> None:
        """Forget the history (the next command fills the window again)."""
        self._bank.reset()

    def step(self, v: float, r: float) -> tuple[float, float]:
        """Filter one command pair (normalised); returns (v, r) clamped to [-1, 1]."""
        if not (math.isfinite(v) and math.isfinite(r)):
            raise ValueError(f"non-finite command (v={v!r}, r={r!r}); commands must be finite")
        x = self._x
        x[0] = v
        x[1] = r
        bank = self._bank.push(x)
        win = self._bank.window()
        if self._linear is not None:
            w, b = self._linear
            y = (w * win[None]).sum(axis=(1, 2)) + b
        else:
            self._win[0] = win
            if self.arch == "proposed":
                wts = self._weights()
                y = (wts * bank).sum(axis=1)
            else:
                y = self._full().astype(np.float64)
        a = float(y[0])
        b = float(y[1])
        return (min(1.0, max(-1.0, a)), min(1.0, max(-1.0, b)))

    def _weights(self) -> np.ndarray:
        if self.backend == "onnx":
            return self._onnx.run(self._win, "w")[0].astype(np.float64)
        with self._torch.inference_mode():
            return self._net.weights(self._twin)[0].double().numpy()

    def _full(self) -> np.ndarray:
        if self.backend == "onnx":
            return self._onnx.run(self._win, "y")[0]
        with self._torch.inference_mode():
            return self._net(self._twin)[0].numpy()


def run_filter(filt, commands: np.ndarray) -> np.ndarray:
    """Run any CommandFilter causally over (N, 2) commands from a reset; returns (N, 2)."""
    filt.reset()
    cmds = np.asarray(commands, dtype=np.float64)
    out = np.empty_like(cmds)
    for i in range(cmds.shape[0]):
        out[i] = filt.step(float(cmds[i, 0]), float(cmds[i, 1]))
    return out


def full_window_outputs(net, commands: np.ndarray, batch: int = 2048) -> np.ndarray:
    """The network on the full (padded) window at every sample: the reference for streaming.

    Returns (N, 2) float64, clamped to [-1, 1].
    """
    import torch

    cmds = np.asarray(commands, dtype=np.float32).T  # (2, N)
    pad = np.concatenate([np.repeat(cmds[:, :1], WINDOW - 1, axis=1), cmds], axis=1)
    views = torch.from_numpy(pad).unfold(1, WINDOW, 1).transpose(0, 1)
    outs = []
    with torch.inference_mode():
        for s in range(0, views.shape[0], batch):
            outs.append(net(views[s : s + batch].contiguous()).double())
    return torch.cat(outs).clamp(-1.0, 1.0).numpy()
