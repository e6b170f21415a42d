"""Figures for runs and reports (matplotlib, headless)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import threading  # noqa: E402

import matplotlib.ticker  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from hhi_ml.metrics import r2  # noqa: E402

UNITS = {"v": "m/s", "omega": "rad/s"}


def _fixed_margins(fig, left=0.75, right=0.2, bottom=0.55, top=0.6, wspace=0.3) -> None:
    """Margins in inches, set once: a study draws two figures for each of hundreds of decoders, and
    ``tight_layout`` measured every tick label to place them (0.15 s of the 0.25 s a figure took)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h, wspace=wspace)


class _Drawn(threading.local):
    """Figures kept for drawing again, per thread: a grid logs the same two figures for each of
    hundreds of runs, and most of a fresh figure's cost is building its axes and ticks and
    measuring text the last one had measured already (a kept figure keeps its renderer, whose
    text metrics are cached): about a third of the time."""

    def __init__(self):
        self.figures: dict = {}


_DRAWN = _Drawn()


def _agg_figure(**kwargs) -> Figure:
    """A figure outside pyplot with its own Agg canvas (so its renderer, and its text cache, last)."""
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def _kept(key, build):
    """The figure kept under ``key`` (built by ``build()`` the first time), with its artists."""
    if key not in _DRAWN.figures:
        _DRAWN.figures[key] = build()
    return _DRAWN.figures[key]


def _rescale(ax, *xys) -> None:
    """Data limits from these points only (NaN ignored), then autoscale as a fresh axes would."""
    ax.ignore_existing_data_limits = True
    for xy in xys:
        xy = np.asarray(xy, float).reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy):
            ax.update_datalim(xy)
    ax.autoscale_view()


def predicted_vs_actual(y_true: np.ndarray, y_pred: np.ndarray, outputs, title: str = "", reuse: bool = False):
    """The study's correlation plots: one panel per output, identity line, R² in the title.

    ``reuse``: draw into this thread's kept figure of these outputs (it stays valid until the next
    call with ``reuse`` and the same outputs: save it before), not a new one."""
    outputs = tuple(outputs)
    if reuse:
        fig, panels = _kept(("predicted_vs_actual", outputs), lambda: _pva_figure(outputs, _agg_figure))
    else:
        fig, panels = _pva_figure(outputs, plt.figure)
    scores = r2(y_true, y_pred)
    for i, (ax, points, identity) in enumerate(panels):
        points.set_offsets(np.column_stack([y_true[:, i], y_pred[:, i]]))
        lo, hi = np.nanmin(y_true[:, i]), np.nanmax(y_true[:, i])
        identity.set_data([lo, hi], [lo, hi])
        ax.set_title(f"{outputs[i]}: R² = {scores[i]:.3f}")
        _rescale(ax, points.get_offsets(), identity.get_xydata())
    fig.suptitle(title)
    return fig


def _pva_figure(outputs, make):
    fig = make(figsize=(4.2 * len(outputs), 4))
    axes = fig.subplots(1, len(outputs), squeeze=False)
    panels = []
    for ax, out in zip(axes[0], outputs):
        points = ax.scatter([], [], s=3, alpha=0.3)
        identity, = ax.plot([], [], "k--", lw=1)
        unit = UNITS.get(out, "")
        ax.set(xlabel=f"actual {out} [{unit}]", ylabel=f"predicted {out} [{unit}]")
        panels.append((ax, points, identity))
    _fixed_margins(fig, top=0.75)
    return fig, panels


def residuals_over_time(time: np.ndarray, y_true: np.ndarray, y_pred: np.ndarray, outputs, title: str = ""):
    """Actual, predicted and residual against time for one held-out trial."""
    fig, axes = plt.subplots(len(outputs), 1, figsize=(8, 2.6 * len(outputs)), squeeze=False, sharex=True)
    for i, (ax, out) in enumerate(zip(axes[:, 0], outputs)):
        ax.plot(time, y_true[:, i], label="actual", lw=1.2)
        ax.plot(time, y_pred[:, i], label="predicted", lw=1.2)
        ax.plot(time, y_pred[:, i] - y_true[:, i], label="residual", lw=0.8, color="grey")
        ax.set(ylabel=f"{out} [{UNITS.get(out, '')}]")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time in trial [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def loss_curves(train: list[float], val: list[float], best_epoch: int | None = None, title: str = "",
                reuse: bool = False):
    """Training and validation loss per epoch (log scale), the best epoch marked; ``reuse`` as in
    :func:`predicted_vs_actual`."""
    fig, (ax, lines, best) = (_kept("loss_curves", lambda: _loss_figure(_agg_figure)) if reuse
                              else _loss_figure(plt.figure))
    for line, values in zip(lines, (train, val)):
        line.set_data(np.arange(1, len(values) + 1), values)
    marked = best_epoch is not None and best_epoch >= 0
    best.set_visible(marked)
    best.set_label("best" if marked else "_best")  # no legend entry for a line not drawn
    if marked:
        best.set_xdata([best_epoch + 1, best_epoch + 1])
    ax.relim(visible_only=True)
    ax.autoscale_view()
    ax.set_title(title)
    ax.legend()
    return fig


def _loss_figure(make):
    fig = make(figsize=(6, 3.5))
    ax = fig.subplots()
    lines = ax.plot([], [], label="train")[0], ax.plot([], [], label="validation")[0]
    best = ax.axvline(1, color="k", ls=":", lw=1, label="best")
    ax.set(xlabel="epoch", ylabel="MSE (z-scored)", yscale="log")
    # a loss spans a decade or two: label 2× and 5× of each power too, and only those (each label costs)
    ax.yaxis.set_minor_locator(matplotlib.ticker.LogLocator(subs=(2.0, 5.0)))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%.2g"))
    _fixed_margins(fig, left=0.8, top=0.45)
    return fig, (ax, lines, best)
