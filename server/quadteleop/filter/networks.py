"""The paper's network (section IV-B) and the neural baselines (section V-C).

Every network maps a window ``x`` of shape (B, 2, 250) -- channels (v̂, r̂),
oldest sample first -- to commands (B, 2) = (v, r) for the current sample.

:class:`ProposedFilterNet` (``arch="proposed"``)::

    x ──► filter bank (fixed, 64 per channel) ──────────────────┐
    │                                                            ├─► Σ softmax(w)·bank ─► (v, r)
    └─► [x/s, x] ─► CNN (6 conv + 4 max-pool, ReLU) ┐            │
    └─► bank summary ───────────────────────────────┴─► 128 ─► 2 heads ─► softmax(64) each

What the selector sees (see docs/filter.md):

* each channel of the window divided by its largest magnitude in the window ``s``
  (floored at ``eps``) -- the *shape* of the input, which carries over across
  amplitudes -- and, with ``raw_input=True`` (default), the raw window too, so an
  expert who is not scale invariant can still be learned;
* a first convolution per input channel, without bias, followed by ``|·|``, and a
  summary of the bank, ``d_i = (MA_i - x_t) / s`` as ``|d_i|`` and ``d_i x_t / s``,
  plus ``|x_t| / s`` (and ``s``): all even in each channel's sign.

The output is a convex combination of the bank and the bank is linear, so the
filter is exactly sign-equivariant per channel (a left turn is handled like a
right turn); with ``raw_input=False`` it is also exactly scale-equivariant.

Baselines: :class:`DenseNet` (10 dense layers) and :class:`ConvNet` (a 10-layer
CNN: 6 conv + 4 max-pool as above, plain first layer, a dense regression head),
and :class:`LinearFIR` (the least-squares "standard filter", see baselines).
"""

from __future__ import annotations

import torch
from torch import nn

from .bank import MA_WINDOWS, N_BANK, WINDOW, bank_matrix

N_MA = len(MA_WINDOWS)

ARCHS = ("proposed", "dense", "cnn", "linear")


class FilterBank(nn.Module):
    """Non-trainable bank: (B, C, 250) -> (B, C, 64) (see :mod:`quadteleop.filter.bank`)."""

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("matrix_t", torch.from_numpy(bank_matrix().T.copy()).float())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.matmul(x, self.matrix_t)


def _backbone(c_in: int, c1: int, c: int, grouped_abs: bool) -> tuple[nn.Module, nn.Module, int]:
    """6 convolutions and 4 max-pools; returns (first conv, rest, flattened size)."""
    first = nn.Conv1d(
        c_in,
        c1 * (c_in if grouped_abs else 1),
        5,
        padding=2,
        groups=c_in if grouped_abs else 1,
        bias=not grouped_abs,
    )
    cf = first.out_channels
    rest = nn.Sequential(
        nn.MaxPool1d(4),  # 250 -> 62 samples
        nn.Conv1d(cf, c, 5, padding=2),
        nn.ReLU(),
        nn.MaxPool1d(2),  # 31
        nn.Conv1d(c, c, 5, padding=2),
        nn.ReLU(),
        nn.MaxPool1d(2),  # 15
        nn.Conv1d(c, c, 3, padding=1),
        nn.ReLU(),
        nn.MaxPool1d(2),  # 7
        nn.Conv1d(c, c, 3, padding=1),
        nn.ReLU(),
        nn.Conv1d(c, c, 3, padding=1),
        nn.ReLU(),
        nn.Flatten(),
    )
    return first, rest, c * 7


class ProposedFilterNet(nn.Module):
    """The paper's filter: softmax selection over a fixed filter bank, per channel."""

    def __init__(
        self,
        c1: int = 8,
        channels: int = 24,
        features: int = 128,
        hidden: int = 64,
        dropout: float = 0.1,
        eps: float = 0.05,
        raw_input: bool = True,
    ) -> None:
        super().__init__()
        self.eps = float(eps)
        self.raw_input = bool(raw_input)
        self.bank = FilterBank()
        n_in = 4 if self.raw_input else 2
        self.first, self.rest, flat = _backbone(n_in, c1, channels, grouped_abs=True)
        n_summary = 2 * (2 * N_MA + 1 + int(self.raw_input))
        self.features = nn.Sequential(
            nn.Linear(flat + n_summary, features), nn.ReLU(), nn.Dropout(dropout)
        )
        self.heads = nn.ModuleList(
            nn.Sequential(nn.Linear(features, hidden), nn.ReLU(), nn.Linear(hidden, N_BANK))
            for _ in range(2)
        )

    def weights(self, x: torch.Tensor) -> torch.Tensor:
        """Softmax weights over the bank, (B, 2, 64); each row sums to 1."""
        scale = x.abs().amax(dim=-1, keepdim=True).clamp_min(self.eps)
        xin = torch.cat([x / scale, x], dim=1) if self.raw_input else x / scale
        h = self.first(xin).abs()
        f = self.features(torch.cat([self.rest(h), self.summary(x, scale)], dim=1))
        logits = torch.stack([head(f) for head in self.heads], dim=1)
        return torch.softmax(logits, dim=-1)

    def summary(self, x: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        """What the heads need besides the CNN: how far each moving average is from the
        current sample, relative to the window's scale (even in each channel's sign)."""
        cur = x[..., -1:]
        d = (self.bank(x)[..., :N_MA] - cur) / scale
        parts = [d.abs(), d * cur / scale, (cur / scale).abs()]
        if self.raw_input:
            parts.append(scale)
        return torch.cat(parts, dim=-1).flatten(1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (self.weights(x) * self.bank(x)).sum(dim=-1)


class DenseNet(nn.Module):
    """Baseline: 10 fully connected layers on the flattened window."""

    def __init__(self, width: int = 128, dropout: float = 0.5) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Flatten(), nn.Linear(2 * WINDOW, width), nn.ReLU()]
        for i in range(8):
            layers += [nn.Linear(width, width), nn.ReLU()]
            if i == 7:
                layers.append(nn.Dropout(dropout))
        layers.append(nn.Linear(width, 2))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ConvNet(nn.Module):
    """Baseline: a 10-layer CNN (6 conv + 4 max-pool) with a dense regression head."""

    def __init__(
        self, c1: int = 16, channels: int = 24, features: int = 128, dropout: float = 0.5
    ) -> None:
        super().__init__()
        self.first, self.rest, flat = _backbone(2, c1, channels, grouped_abs=False)
        self.head = nn.Sequential(
            nn.Linear(flat, features), nn.ReLU(), nn.Dropout(dropout), nn.Linear(features, 2)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.rest(torch.relu(self.first(x))))


class LinearFIR(nn.Module):
    """The "standard filter": each output a linear FIR of both channels' windows plus a bias."""

    def __init__(self) -> None:
        super().__init__()
        self.linear = nn.Linear(2 * WINDOW, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.linear(x.flatten(1))


_CLASSES = {"proposed": ProposedFilterNet, "dense": DenseNet, "cnn": ConvNet, "linear": LinearFIR}


def _network_class(arch: str) -> type[nn.Module]:
    try:
        return _CLASSES[arch]
    except KeyError:
        raise ValueError(f"unknown architecture {arch!r}; choose from {', '.join(ARCHS)}") from None


def full_config(arch: str, **config) -> dict:
    """Every constructor argument of ``arch`` with its value: the defaults overlaid by
    ``config``. Model files store this, so a later change of defaults cannot change (or
    break) a saved model."""
    import inspect

    params = inspect.signature(_network_class(arch).__init__).parameters
    unknown = set(config) - set(params)
    if unknown:
        raise ValueError(f"{arch} network has no setting(s) {sorted(unknown)}")
    out = {n: p.default for n, p in params.items() if n != "self" and p.default is not p.empty}
    out.update(config)
    return out


def build_network(arch: str, **config) -> nn.Module:
    """Construct a network by architecture name (one of :data:`ARCHS`)."""
    return _network_class(arch)(**config)
