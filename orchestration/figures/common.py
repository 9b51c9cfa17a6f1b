"""What every figure shares: columns found by variable name, new figures on the Agg canvas,
writing them in a figure format, log axes by decades, titles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

from ..files.atomic import atomic_path
from ..results.files import FIGURE_FORMATS
from ..results.metrics import find_column
from ..system.builtin import CHANNELS as SYSTEM_CHANNELS

#: resolution of the PNG figures [dots per inch] (PDF and SVG are vector graphics; their 3-D
#: surfaces are embedded as images at this resolution)
DPI = 200
#: (variable name of tau_i, unit, paper symbol index, description), i = 1, 2, 3; the names
#: are the systems' channels, the units those of a force and two moments as plotted
CHANNELS = tuple((name, unit, i, name.replace("_", " ")) for i, (name, unit) in
                 enumerate(zip(SYSTEM_CHANNELS, ("N", "N m", "N m")), start=1))


def _names(array) -> tuple[str, ...]:
    if array is None or array.dtype.names is None:
        return ()
    return array.dtype.names


def _channel_columns(signals, name: str) -> dict[str, str | None]:
    """Columns u, v, tau, effectiveness of one channel (any of them may be None)."""
    index = next(i for n, _, i, _ in CHANNELS if n == name)
    ideal = find_column(signals, f"{name}_ideal")
    actuator = ideal.split(".", 1)[0] if ideal and "." in ideal else None
    return {
        "u": find_column(signals, f"{name}_command"),
        "v": ideal,
        # tau is the output of the block that also has v (the actuator), if any
        "tau": find_column(signals, name, component=actuator),
        "effectiveness": find_column(signals, f"effectiveness[{index}]", component=actuator),
    }


def has_channels(signals) -> bool:
    """True when ``signals`` holds at least one actuator output tau_i."""
    return any(_channel_columns(signals, name)["tau"] is not None for name, *_ in CHANNELS)


def _time(array) -> np.ndarray:
    if "time" not in _names(array):
        raise KeyError("the array has no 'time' column")
    return np.asarray(array["time"], dtype=float)


def _signal(signals, variable: str, required: bool = True):
    column = find_column(signals, variable)
    if column is None:
        if required:
            raise KeyError(f"no column for variable {variable!r} in the signals "
                           f"(columns: {', '.join(_names(signals))})")
        return None
    return np.asarray(signals[column], dtype=float)


def _failure_time(signals, column: str | None) -> float | None:
    """First time the effectiveness column drops below 1 (the actuator failure), or None."""
    if column is None:
        return None
    values = np.asarray(signals[column], dtype=float)
    below = np.flatnonzero(values < 1.0 - 1e-9)
    return float(_time(signals)[below[0]]) if below.size else None


def _new_figure(**kwargs) -> Figure:
    figure = Figure(**kwargs)
    FigureCanvasAgg(figure)
    return figure


#: the margin a title keeps from the figure's edges, as a share of the figure's width
TITLE_MARGIN = 0.03


def _room(text, renderer, box) -> float:
    """The width [px] ``text`` can take where it is anchored (centred, left or right) and stay
    :data:`TITLE_MARGIN` inside the figure's box."""
    extent = text.get_window_extent(renderer)
    margin = TITLE_MARGIN * box.width
    align = text.get_horizontalalignment()
    if align == "left":
        return box.x1 - margin - extent.x0
    if align == "right":
        return extent.x1 - box.x0 - margin
    centre = 0.5 * (extent.x0 + extent.x1)
    return 2.0 * (min(centre - box.x0, box.x1 - centre) - margin)


def fit_titles(figure: Figure) -> bool:
    """Wrap each title of ``figure`` (its suptitle, the axes' titles) that does not fit inside
    the figure where it is anchored at spaces, into as few lines as fit (a run label with many
    overrides is long: a title wider than the figure is clipped at its edges). True when one
    was wrapped (the figure must then be laid out again)."""
    import textwrap

    renderer = figure.canvas.get_renderer()
    texts = [figure._suptitle] + [t for ax in figure.axes
                                  for t in (ax.title, ax._left_title, ax._right_title)]
    wrapped = False
    for text in texts:
        if text is None or not text.get_text():
            continue
        limit = _room(text, renderer, figure.bbox)
        width = text.get_window_extent(renderer).width
        if width <= limit:
            continue
        original = text.get_text()
        longest = max(len(line) for line in original.splitlines())
        columns = max(8, int(longest * limit / width))  # a first guess, narrowed until it fits
        while True:
            text.set_text("\n".join(textwrap.fill(line, columns, break_on_hyphens=False)
                                    for line in original.splitlines()))
            if text.get_window_extent(renderer).width <= limit or columns <= 8:
                break
            columns -= max(1, columns // 20)
        wrapped = True
    return wrapped


def _save(figure: Figure, path: Path, tight: bool = False) -> Path:
    """Write the figure in the format of the path's suffix (png, pdf, svg) and free it. 2-D
    figures are laid out by ``tight_layout`` already (again when a title had to be wrapped,
    :func:`fit_titles`); ``tight`` (a second draw) crops the 3-D ones, whose labels stick out
    of the axes box."""
    path = Path(path)
    suffix = path.suffix.lstrip(".").lower()
    if suffix not in FIGURE_FORMATS:
        raise ValueError(f"figure file {path}: format {suffix!r} is not one of "
                         f"{', '.join(FIGURE_FORMATS)}")
    if fit_titles(figure) and not tight and not isinstance(figure.get_layout_engine(),
                                                           ConstrainedLayoutEngine):
        figure.tight_layout()  # room for the lines the wrapped titles took (constrained: drawn)
    try:
        with atomic_path(path) as partial:  # whole or not at all (a full disk, Ctrl-C)
            figure.savefig(partial, format=suffix, dpi=DPI,
                           bbox_inches="tight" if tight else None)
    finally:
        figure.clear()
    return path


def _check_format(figure_format: str) -> str:
    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"figure format {figure_format!r}: expected one of "
                         f"{', '.join(FIGURE_FORMATS)}")
    return figure_format


def decade_log_axis(ax, axis: str = "y") -> None:
    """A clean log axis: limits widened to whole decades around the positive data of the
    axes' lines, one labelled major tick per decade (at most about 8 labels, 10^k notation),
    unlabelled minor ticks at 2..9 x 10^k."""
    values = [np.asarray(line.get_ydata() if axis == "y" else line.get_xdata(), dtype=float)
              for line in ax.get_lines()]
    data = np.concatenate(values) if values else np.array([])
    data = data[np.isfinite(data) & (data > 0)]
    target = ax.yaxis if axis == "y" else ax.xaxis
    if data.size:
        low, high = math.floor(math.log10(data.min())), math.ceil(math.log10(data.max()))
        high = max(high, low + 1)
        (ax.set_ylim if axis == "y" else ax.set_xlim)(10.0 ** low, 10.0 ** high)
    target.set_major_locator(ticker.LogLocator(base=10.0, numticks=9))
    target.set_major_formatter(ticker.LogFormatterSciNotation(base=10.0))
    target.set_minor_locator(ticker.LogLocator(base=10.0, subs=np.arange(2, 10) * 0.1,
                                               numticks=100))
    target.set_minor_formatter(ticker.NullFormatter())


def late_start(time: np.ndarray) -> float:
    """Start of the late part of a run shown on its own scale: its last half, the window of
    the metrics' ``*_last_half`` values (t >= 5 s in the paper's 10 s run) [s]."""
    return float(time[0] + 0.5 * (time[-1] - time[0])) if len(time) else 0.0


def _title(prefix: str, text: str) -> str:
    return f"{prefix}: {text}" if prefix else text


def _clip_start_peaks(ax, time: np.ndarray, arrays: list[np.ndarray], unit: str,
                      fraction: float = 0.01) -> None:
    """Limit the y range to the data after the first ``fraction`` of the run when the start
    holds peaks far outside it (more than 30 % of that range beyond it); note the peak."""
    if not arrays or len(time) < 10:
        return
    later = time >= time[0] + fraction * (time[-1] - time[0])
    if later.sum() < 2 or later.all():
        return
    data = np.vstack(arrays)
    lo, hi = np.nanmin(data[:, later]), np.nanmax(data[:, later])
    full_lo, full_hi = np.nanmin(data), np.nanmax(data)
    span = max(hi - lo, 1e-12)
    if full_lo >= lo - 0.3 * span and full_hi <= hi + 0.3 * span:
        return
    pad = 0.08 * span
    ax.set_ylim(lo - pad, hi + pad)
    peaks = [v for v in (full_lo, full_hi) if v < lo - pad or v > hi + pad]
    text = ", ".join(f"{v:.3g}" for v in peaks)
    ax.annotate(f"start peak {text} {unit} (off scale)", (0.01, 0.03), xycoords="axes fraction",
                fontsize=8, color="0.35", ha="left", va="bottom")

