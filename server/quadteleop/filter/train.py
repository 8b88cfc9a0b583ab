"""Training the command filter from novice/expert pairs.

Data: every sample ``t`` of a pair gives one example, the novice window of the
last 250 samples (padded at the start with the first sample) and the expert's
(v, r) at ``t``. Each epoch draws a fixed number of windows (default 2048),
favouring windows where something happens (weight 0.2, plus 1 for a novice
change in the window or a novice-expert gap, plus 5 x that gap), so training
time does not grow with the length of the takes.

Augmentation (paper, section V-C): every drawn window gets a random sign per
channel and, with probability 0.5, a random amplitude factor in [0.3, 1] per
channel (``scale_aug``), applied to novice and expert alike; half the windows keep
their amplitude because experts are only approximately scale invariant.
Delays are implicit: a window is the same whatever the absolute time, and windows
near the start see the start-up padding, as a delayed take would.

Validation and stopping rule: the validation set is up to 4096 training windows
under their own fixed augmentation (another draw of scales and signs), weighted
like the training draws. Nothing is held out: with five demonstrations each
manoeuvre may appear once, and holding out its event blocks (tried first) could
leave the network unable to learn that manoeuvre. Training stops when the validation MSE has
not improved by at least ``min_rel_delta`` (1 %) for ``patience`` (20) epochs,
but not before ``min_epochs`` (40; learning the v dip of a reversal can take a
plateau of 20 epochs), or at ``epochs`` (100); the weights of the best validation
epoch are restored. Every ``patience // 2`` epochs without such an improvement
the learning rate is multiplied by ``lr_decay`` (0.5). (The paper stops once the
validation loss is below 1e-2; our losses pass that within the first epochs, so
that rule would stop long before the network generalises.)

Hyper-parameters follow the paper's Table I -- Adam, L2 1e-6 (as Adam weight
decay), batch 64 -- with two departures: learning rate 1e-3 (paper 2e-4) so that
training fits in a minute on two CPU cores, and dropout 10 % for the proposed
network (paper 50 %; in development trials 50 % about doubled the Fig. 7 loss
with 5 demonstrations; the baselines keep 50 %). Both are arguments (``lr``,
``config={"dropout": 0.5}``).

Threads: training runs on one intra-op thread by default (``threads=1``): on a
2-core machine shared with simulations, two torch threads were up to 5x slower
than one, because of oversubscription.

Cancelling: ``progress(epoch, total, train_loss, val_loss)`` is called after
every epoch. If it returns ``False``, training stops after that epoch and the
best weights so far are kept (``TrainResult.cancelled`` is True, the model is
still written to ``out``). If it raises, the exception propagates and nothing is
written.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..demos.formats import Pair, collect_pair_files, read_pair_csv
from .bank import WINDOW

ProgressFn = Callable[[int, int, float, float], "bool | None"]


#: Validation windows per forward pass: one big batch is slower on one CPU thread, and 64
#: was the fastest of 4096, 256 and 64 tried; the per-window outputs are the same.
VAL_CHUNK = 64


@dataclass
class TrainResult:
    """What :func:`train_filter` returns."""

    model: object  # torch.nn.Module in eval mode
    arch: str
    config: dict
    card: dict
    train_losses: list[float] = field(default_factory=list)
    val_losses: list[float] = field(default_factory=list)
    best_epoch: int = 0
    best_val_loss: float = float("nan")
    cancelled: bool = False
    path: Path | None = None


def _load_pairs(pairs: Sequence[Pair | str | Path]) -> tuple[list[Pair], list[dict]]:
    out, used = [], []
    items = list(pairs)
    if not items:
        raise ValueError("no training pairs given")
    paths = [p for p in items if not isinstance(p, Pair)]
    files = collect_pair_files(paths) if paths else []
    for p in [q for q in items if isinstance(q, Pair)]:
        out.append(p)
        used.append({"name": p.manoeuvre, "source": p.source, "samples": len(p)})
    for f in files:
        p = read_pair_csv(f)
        out.append(p)
        used.append(
            {
                "file": str(f),
                "sha256": hashlib.sha256(f.read_bytes()).hexdigest()[:16],
                "source": p.source,
                "manoeuvre": p.manoeuvre,
                "samples": len(p),
            }
        )
    return out, used


class WindowData:
    """Windows over a list of pairs: ``X[i]`` (2, 250) novice, ``Y[i]`` (2,) expert."""

    def __init__(self, pairs: list[Pair]) -> None:
        import torch

        self.series = []
        self.targets = []
        self.index = []  # (pair, t)
        for k, p in enumerate(pairs):
            nov = p.novice.as_array().T.astype(np.float32)  # (2, N)
            exp = p.expert.as_array().T.astype(np.float32)
            pad = np.concatenate([np.repeat(nov[:, :1], WINDOW - 1, axis=1), nov], axis=1)
            self.series.append(torch.from_numpy(pad))
            self.targets.append(torch.from_numpy(exp))
            self.index.extend((k, t) for t in range(nov.shape[1]))
        self.index = np.asarray(self.index, dtype=np.int64)
        self.views = [s.unfold(1, WINDOW, 1).transpose(0, 1) for s in self.series]  # (N,2,250)

    def __len__(self) -> int:
        return len(self.index)

    def activity(self) -> np.ndarray:
        """Sampling weight of each window beyond the base 0.2: 1 where the novice window
        moves or novice and expert differ, plus 5 x the novice-expert gap (so that the
        moments where the expert departs most from the novice -- a v dip -- are drawn often)."""
        from numpy.lib.stride_tricks import sliding_window_view

        acts = []
        for s, y in zip(self.series, self.targets, strict=True):
            a = s.numpy()
            win = sliding_window_view(a, WINDOW, axis=1)  # (2, N, 250)
            rng = (win.max(axis=-1) - win.min(axis=-1)).max(axis=0)
            gap = np.abs(y.numpy() - a[:, WINDOW - 1 :]).max(axis=0)
            acts.append(((rng > 1e-3) | (gap > 1e-3)).astype(np.float64) + 5.0 * gap)
        return np.concatenate(acts)

    def batch(self, rows: np.ndarray):
        import torch

        idx = self.index[rows]
        x = torch.stack([self.views[k][t] for k, t in idx])
        y = torch.stack([self.targets[k][:, t] for k, t in idx])
        return x, y


def _augment(x, y, gen, scale=(0.3, 1.0, 0.5)):
    """Per-window, per-channel random sign; with probability ``scale[2]`` also a
    random amplitude factor in ``[scale[0], scale[1]]``; same for novice and expert."""
    import torch

    b = x.shape[0]
    lo, hi, p = scale
    k = torch.empty(b, 2, 1).uniform_(lo, hi, generator=gen)
    keep = torch.rand(b, 2, 1, generator=gen) >= p
    k = torch.where(keep, torch.ones_like(k), k)
    sign = torch.randint(0, 2, (b, 2, 1), generator=gen).float() * 2 - 1
    k = k * sign
    return x * k, y * k[:, :, 0]


def evaluate(model, pairs: Sequence[Pair], batch: int = 2048) -> float:
    """MSE (normalised units) of a model over every sample of ``pairs``, no augmentation."""
    import torch

    data = WindowData(list(pairs))
    tot, n = 0.0, 0
    model.eval()
    with torch.no_grad():
        for s in range(0, len(data), batch):
            rows = np.arange(s, min(s + batch, len(data)))
            x, y = data.batch(rows)
            out = model(x).clamp(-1.0, 1.0)
            tot += float(((out - y) ** 2).sum())
            n += y.numel()
    return tot / max(n, 1)


def _fit_linear(data: WindowData, ridge: float = 1e-6):
    """Least-squares FIR: y = W·window + b over every window of the data."""
    import torch

    from .networks import LinearFIR

    x, y = data.batch(np.arange(len(data)))
    a = np.concatenate([x.reshape(len(data), -1).double().numpy(), np.ones((len(data), 1))], 1)
    ata = a.T @ a + ridge * len(data) * np.eye(a.shape[1])
    sol = np.linalg.solve(ata, a.T @ y.double().numpy())  # (501, 2)
    net = LinearFIR()
    with torch.no_grad():
        net.linear.weight.copy_(torch.from_numpy(sol[:-1].T.copy()).float())
        net.linear.bias.copy_(torch.from_numpy(sol[-1].copy()).float())
    return net.eval()


def train_filter(
    pairs: Sequence[Pair | str | Path],
    arch: str = "proposed",
    epochs: int = 100,
    seed: int = 0,
    progress: ProgressFn | None = None,
    out: str | Path | None = None,
    *,
    lr: float = 1e-3,
    weight_decay: float = 1e-6,
    batch_size: int = 64,
    windows_per_epoch: int = 2048,
    patience: int = 20,
    min_epochs: int = 40,
    min_rel_delta: float = 0.01,
    lr_decay: float = 0.5,
    cosine: bool = False,
    augment: bool = True,
    scale_aug: tuple[float, float, float] = (0.3, 1.0, 0.5),
    config: dict | None = None,
    threads: int | None = None,
) -> TrainResult:
    """Train a command filter on novice/expert pairs (Pair objects, CSV files or folders).

    ``arch``: ``proposed`` | ``dense`` | ``cnn`` | ``linear`` (least squares, no
    epochs). Deterministic for a seed on a given machine and thread count.
    Returns a :class:`TrainResult`; with ``out`` it also writes the model and its
    JSON card. See the module docstring for the stopping rule and cancelling.

    Example::

        >>> res = train_filter(["recordings/synthetic"], epochs=50, seed=0,
        ...                    progress=lambda e, n, tl, vl: print(e, tl, vl))
    """
    import torch

    from .. import __version__ as pkg_version
    from .model_io import save_model
    from .networks import ARCHS, build_network, full_config

    if arch not in ARCHS:
        raise ValueError(f"unknown architecture {arch!r}; choose from {', '.join(ARCHS)}")
    if epochs < 1:
        raise ValueError("epochs must be at least 1")
    t_start = time.perf_counter()
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(threads or 1)
    try:
        plist, used = _load_pairs(pairs)
        rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        gen = torch.Generator().manual_seed(seed)

        data = WindowData(plist)
        activity = data.activity()
        # validation: the training windows under a different, fixed augmentation (with a
        # handful of demonstrations every event matters, so none is held out)
        train_rows = np.arange(len(data))
        val_rows = train_rows

        config = full_config(arch, **(config or {}))
        result = TrainResult(model=None, arch=arch, config=config, card={})
        if arch == "linear":
            net = _fit_linear(data)
            tl = evaluate(net, plist)
            result.train_losses, result.val_losses = [tl], [tl]
            result.best_epoch, result.best_val_loss = 1, tl
            if progress is not None:
                progress(1, 1, tl, tl)
            stop_rule = "closed-form least squares (ridge 1e-6 per sample)"
        else:
            net = build_network(arch, **config)
            opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
            prob = 0.2 + activity[train_rows]
            prob = prob / prob.sum()
            # fixed validation set (augmented once), weighted like the training draws
            vr = val_rows
            if vr.size > 4096:
                vr = np.sort(rng.choice(vr, size=4096, replace=False))
            wv = torch.from_numpy(0.2 + activity[vr]).float()[:, None]
            wv = wv / wv.mean()
            xv, yv = data.batch(vr)
            if augment:
                xv, yv = _augment(xv, yv, torch.Generator().manual_seed(seed + 1), scale_aug)
            best_state, best_val, bad = None, float("inf"), 0
            steps = max(1, windows_per_epoch // batch_size)
            for epoch in range(1, epochs + 1):
                if cosine:  # cosine annealing of the learning rate over the epoch budget
                    f_lr = 0.5 * (1.0 + np.cos(np.pi * (epoch - 1) / epochs))
                    for grp in opt.param_groups:
                        grp["lr"] = lr * (0.02 + 0.98 * f_lr) * grp.get("plateau", 1.0)
                net.train()
                tot = 0.0
                for _ in range(steps):
                    rows = rng.choice(train_rows, size=batch_size, p=prob)
                    x, y = data.batch(rows)
                    if augment:
                        x, y = _augment(x, y, gen, scale_aug)
                    loss = torch.mean((net(x) - y) ** 2)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    tot += float(loss.detach())
                net.eval()
                with torch.no_grad():  # in chunks: faster on one thread than one batch
                    pred = torch.cat([net(xv[k : k + VAL_CHUNK]) for k in range(0, len(xv), VAL_CHUNK)])
                    vl = float(torch.mean(wv * (pred.clamp(-1, 1) - yv) ** 2))
                tl = tot / steps
                result.train_losses.append(tl)
                result.val_losses.append(vl)
                if vl < best_val * (1.0 - min_rel_delta):
                    bad = 0  # a significant improvement resets the patience counter
                else:
                    bad += 1
                    if bad % max(1, patience // 2) == 0:  # plateau: lower the learning rate
                        for grp in opt.param_groups:
                            grp["plateau"] = grp.get("plateau", 1.0) * lr_decay
                            grp["lr"] *= lr_decay
                if vl < best_val:
                    best_val, result.best_epoch = vl, epoch
                    best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
                keep_going = True
                if progress is not None:
                    keep_going = progress(epoch, epochs, tl, vl) is not False
                if not keep_going:
                    result.cancelled = True
                    break
                if epoch >= min_epochs and bad >= patience:
                    break
            net.load_state_dict(best_state)
            net.eval()
            result.best_val_loss = best_val
            stop_rule = (
                f"early stopping on validation MSE: stop after {patience} epochs "
                f"without a {min_rel_delta:.0%} improvement (min {min_epochs}, max "
                f"{epochs} epochs; lr x{lr_decay} every {max(1, patience // 2)} "
                f"epochs without one); best weights restored"
            )
        result.model = net
        elapsed = time.perf_counter() - t_start
        result.card = {
            "kind": "quadteleop command filter",
            "arch": arch,
            "config": config,
            "version": pkg_version,
            "date": _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
            "seed": seed,
            "data": {
                "pairs": used,
                "n_pairs": len(plist),
                "samples": len(data),
                "train_windows": int(train_rows.size),
                "val_windows": int(val_rows.size),
                "synthetic": all(u.get("source") == "synthetic" for u in used),
            },
            "hyperparameters": {
                "optimizer": "Adam",
                "lr": lr,
                "weight_decay": weight_decay,
                "batch_size": batch_size,
                "windows_per_epoch": windows_per_epoch,
                "dropout": next(
                    (m.p for m in net.modules() if isinstance(m, torch.nn.Dropout)), None
                ),
                "augment": augment,
                "scale_aug": list(scale_aug) if augment else None,
            },
            "stopping_rule": stop_rule,
            "epochs_run": len(result.train_losses),
            "best_epoch": result.best_epoch,
            "losses": {
                "train": result.train_losses,
                "val": result.val_losses,
                "best_val": result.best_val_loss,
                "final_train_mse_all_samples": evaluate(net, plist),
            },
            "cancelled": result.cancelled,
            "train_time_s": round(elapsed, 2),
            "sample_rate_hz": 200,
            "window": WINDOW,
            "units": "normalised [-1, 1]",
        }
        if out is not None:
            result.path = save_model(net, arch, config, result.card, out)
        return result
    finally:
        torch.set_num_threads(prev_threads)
