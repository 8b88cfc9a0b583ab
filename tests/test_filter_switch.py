"""Filter switches and model swaps between ticks: warmed, crossfaded, never a jump."""

import numpy as np
import pytest

from quadteleop.app.filters import ActiveFilter
from quadteleop.filter import StreamingFilter

MODEL = "models/filter/default.onnx"


@pytest.fixture(scope="module")
def learned_factory():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / MODEL
    return lambda: StreamingFilter.from_file(path)


def run(af: ActiveFilter, cmds) -> np.ndarray:
    return np.array([af.step(v, r) for v, r in cmds])


def test_off_passes_the_raw_command():
    af = ActiveFilter("off")
    out = run(af, [(0.0, 0.0), (1.0, -0.5)])
    assert out[-1].tolist() == [1.0, -0.5]


def test_learned_rises_over_time_on_a_step(learned_factory):
    af = ActiveFilter("learned", learned_factory, "default")
    out = run(af, [(0.0, 0.0)] * 300 + [(1.0, 0.0)] * 300)
    v = out[300:, 0]
    assert v[0] < 0.5  # does not follow the step at once
    rise = int(np.argmax(v >= 0.9 * v[-1])) * 0.005
    assert rise >= 0.3


def test_switch_while_moving_does_not_jump(learned_factory):
    af = ActiveFilter("off", learned_factory, "default")
    t = np.arange(800) * 0.005
    cmds = [(float(0.8 * np.sin(2 * np.pi * 0.5 * x)), 0.2) for x in t]
    out = run(af, cmds[:400])
    af.request("learned")
    assert af.switching
    out2 = run(af, cmds[400:])
    assert not af.switching and af.mode == "learned"
    seq = np.concatenate([out, out2])[:, 0]
    steps = np.abs(np.diff(seq))
    before = steps[200:399].max()
    assert steps[399:].max() <= before * 1.5 + 1e-9


def test_model_swap_names_the_new_version(learned_factory):
    af = ActiveFilter("learned", learned_factory, "default")
    run(af, [(0.6, 0.0)] * 300)
    af.set_model(learned_factory, "v2")
    out = run(af, [(0.6, 0.0)] * 100)
    assert af.model_version == "v2" and not af.switching
    assert np.max(np.abs(np.diff(out[:, 0]))) < 1e-3


def test_unknown_mode_is_refused():
    with pytest.raises(ValueError):
        ActiveFilter("off").request("turbo")
