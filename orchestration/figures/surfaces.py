"""The 3-D surfaces of a run's profiles, gamma(p,t) and alpha(p,t) (the paper's Figs. 4, 5,
7 (a-b)), with the late part on its own scale."""

from __future__ import annotations

import math

import numpy as np
from matplotlib import colors, ticker
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

from ..results.metrics import find_column
from .common import _names, _new_figure, _time, _title, late_start

#: profile base -> (symbol, unit)
_PROFILE_LABELS = {"gamma": (r"\gamma", "m"), "alpha": (r"\alpha", "rad")}


def _positions(count: int, indices=None, length: float = 1.0) -> np.ndarray:
    """p_j = j*s/N of the profile elements (j from ``indices``, default 0..count-1)."""
    j = np.arange(count, dtype=float) if indices is None else np.asarray(indices, dtype=float)
    if j.shape != (count,):
        raise ValueError(f"{j.size} profile indices for {count} profile elements")
    top = j.max() if count else 0.0
    return j * (length / top) if top > 0 else j


def _subsample(count: int, max_rows: int) -> np.ndarray:
    """At most about ``max_rows`` evenly spaced row indices, first and last included."""
    if count <= max_rows:
        return np.arange(count)
    stride = math.ceil((count - 1) / (max_rows - 1))
    return np.unique(np.r_[np.arange(0, count, stride), count - 1])


def surface_figure(profiles, column_base: str = "gamma", *, length: float = 1.0, indices=None,
                   max_rows: int = 200, title: str | None = None, title_prefix: str = "",
                   cmap: str = "viridis", view: tuple[float, float] = (30.0, -60.0),
                   late_from: float | None = None, late_view: bool = True) -> Figure:
    """3-D surface of a profile, gamma(p,t) [m] or alpha(p,t) [rad], as in the paper's Figs. 4,
    5, 7, with a colour bar; beside it (``late_view``) the late part t >= ``late_from`` on its
    own colour and z scale, the residual that the start (the t = 0 shape) dwarfs on the full
    scale. ``late_from`` defaults to :func:`late_start` (the run's last half).

    profiles     structured array: ``time`` and the array column of ``column_base``
    column_base  ``"gamma"`` / ``"alpha"`` (found by variable name) or a full column name
    length       arm length s [m]; indices: profile element indices j (default 0..N),
                 positions p_j = j*s/max(j)
    max_rows     time rows drawn at most per panel (evenly subsampled, the last row kept)

    The full-run axes come first in ``figure.axes`` (label ``"full"``), the late ones are
    labelled ``"late"``; each surface's colour scale (``get_clim``) is the min/max of all the
    data of its time range, drawn or not.
    """
    column = find_column(profiles, column_base)
    if column is None:
        raise KeyError(f"no profile column {column_base!r} (columns: {', '.join(_names(profiles))})")
    values = np.asarray(profiles[column], dtype=float)
    if values.ndim != 2:
        raise ValueError(f"profile column {column!r} has shape {values.shape}, expected (rows, N+1)")
    time = _time(profiles)
    p = _positions(values.shape[1], indices, length)
    base = column.split(".", 1)[-1]
    symbol, unit = _PROFILE_LABELS.get(base, (base, "-"))
    cutoff = late_start(time) if late_from is None else float(late_from)
    late = time >= cutoff
    panels = [("full", np.ones(len(time), dtype=bool))]
    if late_view and late.sum() >= 2 and not late.all():
        panels.append(("late", late))

    figure = _new_figure(figsize=(6.2 * len(panels), 4.9))
    what = {"gamma": "deflection", "alpha": "cross-section rotation"}.get(base, base)
    for k, (label, keep) in enumerate(panels, start=1):
        ax = figure.add_subplot(1, len(panels), k, projection="3d", label=label)
        _surface_panel(ax, time[keep], p, values[keep], max_rows, cmap, view, symbol, unit)
        if label == "late":
            ax.set_title(rf"late part, $t \geq$ {cutoff:g} s (own scale)", fontsize=11)
        elif len(panels) > 1:
            ax.set_title("whole run", fontsize=11)
    figure.suptitle(title or _title(title_prefix, f"{what} ${symbol}(p,t)$"), fontsize=13)
    return figure


def _surface_panel(ax, time: np.ndarray, p: np.ndarray, values: np.ndarray, max_rows: int,
                   cmap: str, view: tuple[float, float], symbol: str, unit: str) -> None:
    """One 3-D surface over (t, p) with its colour bar; colour and z scale: min/max of
    ``values``; small values are labelled in milli-units (the data stay in SI units)."""
    rows = _subsample(len(time), max_rows)
    t_grid, p_grid = np.meshgrid(time[rows], p, indexing="ij")
    low, high = (float(np.nanmin(values)), float(np.nanmax(values))) if values.size else (0, 1)
    if not high > low:
        low, high = low - 0.5 * (abs(low) or 1.0), high + 0.5 * (abs(high) or 1.0)
    surface = ax.plot_surface(t_grid, p_grid, values[rows], rcount=len(rows), ccount=len(p),
                              cmap=cmap, linewidth=0, antialiased=False, shade=False,
                              norm=colors.Normalize(low, high), rasterized=True)
    formatter, shown_unit = _milli_formatter(max(abs(low), abs(high)), unit)
    zlabel = f"${symbol}(p,t)$ [{shown_unit}]"
    ax.set_zlim(low, high)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("p [m]")
    ax.set_zlabel(zlabel, labelpad=6)
    ax.zaxis.set_major_formatter(formatter)
    ax.zaxis.set_major_locator(ticker.MaxNLocator(5))
    if len(time) > 1 and time[-1] > time[0]:
        ax.set_xlim(time[0], time[-1])
    if len(p) > 1 and p[-1] > p[0]:
        ax.set_ylim(p[0], p[-1])
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_box_aspect(None, zoom=0.88)
    colorbar = ax.get_figure().colorbar(surface, ax=ax, shrink=0.6, pad=0.13, label=zlabel)
    colorbar.formatter = formatter
    colorbar.update_ticks()


def _milli_formatter(largest: float, unit: str):
    """(tick formatter, unit shown): values below 0.1 in milli-units (mm, mrad), else as is."""
    if 0 < largest < 0.1 and unit in ("m", "rad"):
        return ticker.FuncFormatter(lambda value, _: f"{1e3 * value:.3g}"), f"m{unit}"
    return ticker.ScalarFormatter(), unit
