"""The run figures drawn again into kept figures look as fresh ones do."""

import io

import numpy as np
import pytest
from PIL import Image

from hhi_ml import plots


def _data(seed: int, scale: float):
    rng = np.random.default_rng(seed)
    y = rng.normal(size=(500, 2)) * scale
    return y, y + rng.normal(size=(500, 2)) * 0.3 * scale


def _png(fig) -> np.ndarray:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return np.asarray(Image.open(buffer))


def test_kept_correlation_figure_follows_each_runs_data():
    big, small = _data(0, 10.0), _data(1, 0.5)
    kept = plots.predicted_vs_actual(*big, ["v", "omega"], "first", reuse=True)
    again = plots.predicted_vs_actual(*small, ["v", "omega"], "second", reuse=True)
    fresh = plots.predicted_vs_actual(*small, ["v", "omega"], "second")
    assert again is kept and fresh is not kept
    for a, f in zip(again.axes, fresh.axes):
        # the limits are the second run's alone, as on a fresh figure (not the union with the first)
        assert a.get_xlim() == pytest.approx(f.get_xlim()) and a.get_ylim() == pytest.approx(f.get_ylim())
        assert a.get_title() == f.get_title()
    assert again._suptitle.get_text() == "second"
    assert np.array_equal(_png(again), _png(fresh))
    plots.plt.close(fresh)


def test_kept_loss_figure_marks_the_best_epoch_only_when_there_is_one():
    train, val = list(np.geomspace(3.0, 0.1, 40)), list(np.geomspace(3.2, 0.2, 40))
    marked = plots.loss_curves(train, val, 12, "a", reuse=True)
    plain = plots.loss_curves(train[:25], val[:25], -1, "b", reuse=True)
    assert plain is marked
    ax = plain.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["train", "validation"]
    assert ax.get_xlim()[1] < 27  # 25 epochs now, not the first run's 40
    fresh = plots.loss_curves(train[:25], val[:25], -1, "b")
    assert ax.get_ylim() == pytest.approx(fresh.axes[0].get_ylim())
    assert np.array_equal(_png(plain), _png(fresh))
    plots.plt.close(fresh)
    again = plots.loss_curves(train, val, 12, "a", reuse=True)
    assert [t.get_text() for t in again.axes[0].get_legend().get_texts()] == ["train", "validation", "best"]
