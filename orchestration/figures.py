"""Figures of a run, in the style of the paper's Figs. 4-8 (Section 4), and run comparisons.

Every function takes plain structured arrays, as recorded by the master
(:class:`~orchestration.master.SimulationResult`) or read back from ``signals.csv`` /
``profiles.csv`` with ``fmpy.util.read_csv``:

* ``signals``: a column ``time`` and one column ``component.variable`` per recorded output;
* ``profiles``: a column ``time`` and array columns ``component.gamma``, ``component.alpha``
  (shape (N+1,), element j at p_j = j*s/N).

Columns are found by their variable name (the part after the first dot), never by the component
name: ``theta``, ``gamma_tip``, ``alpha_tip``; per channel i = 1, 2, 3 (``tip_force``,
``tip_moment``, ``hub_torque``) the command ``<name>_command`` (u_i), the ideal input
``<name>_ideal`` (v_i), the actuator output ``<name>`` (tau_i) and ``effectiveness[i]``.
A free run has no controller or actuator columns: what is missing is left out.

Figures are built as :class:`matplotlib.figure.Figure` objects on the Agg canvas, without
``pyplot``: nothing is shown, nothing stays registered with pyplot, and a figure is freed as
soon as it is no longer referenced. ``*_figure`` functions return the Figure (for inspection);
:func:`write_run_figures`, :func:`comparison_figure` and :func:`write_sweep_figures` write files
in one of :data:`~orchestration.runfiles.FIGURE_FORMATS` (PNG at :data:`DPI` dots per inch,
PDF, SVG: ``--figure-format``). Log axes span whole decades with one label per decade
(:func:`decade_log_axis`); legends sit beside or above the axes, off the curves.

Command line: ``python -m orchestration.figures RUN_DIR [RUN_DIR ...]`` writes each run's
figures next to its CSV files; ``--compare proposed=DIR baseline=DIR --out FILE`` writes a
comparison figure.
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
from pathlib import Path

import numpy as np
from matplotlib import colors, ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

from .metrics import START_TRANSIENT_S, find_column, parameter_value
from .outlock import OutputFolderError, hold_folder
from .runfiles import (FIGURE_FORMATS, FIGURE_NAMES, PROFILES_FILE, SIGNALS_FILE,
                       add_figure_format_option, record_files)

__all__ = [
    "CHANNELS", "DPI", "FIGURE_FORMATS", "find_column", "has_channels", "surface_figure",
    "angle_figure", "channels_figure", "estimates_figure", "energy_figure", "has_estimates",
    "run_figures", "result_run_figures", "save_figure", "write_run_figures", "metric_label",
    "comparison_figure", "build_comparison_figure", "result_figures", "load_run", "moving_rms",
    "decade_log_axis", "late_start", "sweep_figure", "write_sweep_figures", "sweep_labels",
    "add_figure_format_option", "main",
]

#: resolution of the PNG figures [dots per inch] (PDF and SVG are vector graphics; their 3-D
#: surfaces are embedded as images at this resolution)
DPI = 200
#: (variable name of tau_i, unit, paper symbol index, description), i = 1, 2, 3
CHANNELS = (
    ("tip_force", "N", 1, "tip force"),
    ("tip_moment", "N m", 2, "tip moment"),
    ("hub_torque", "N m", 3, "hub torque"),
)
#: profile base -> (symbol, unit)
_PROFILE_LABELS = {"gamma": (r"\gamma", "m"), "alpha": (r"\alpha", "rad")}
#: colours of the paper's Figs. 6 and 8: law u blue, ideal input v red, actuator output tau black
_U_COLOR, _V_COLOR, _TAU_COLOR = "tab:blue", "tab:red", "black"
#: colours of the runs in a comparison, in the order given
_RUN_STYLES = (("tab:blue", "-"), ("tab:red", "--"), ("tab:green", "-."), ("tab:purple", ":"),
               ("tab:orange", "-"), ("tab:brown", "--"))


# ----------------------------------------------------------------------------------- columns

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


def _save(figure: Figure, path: Path, tight: bool = False) -> Path:
    """Write the figure in the format of the path's suffix (png, pdf, svg) and free it. 2-D
    figures are laid out by ``tight_layout`` already; ``tight`` (a second draw) crops the 3-D
    ones, whose labels stick out of the axes box."""
    path = Path(path)
    suffix = path.suffix.lstrip(".").lower()
    if suffix not in FIGURE_FORMATS:
        raise ValueError(f"figure file {path}: format {suffix!r} is not one of "
                         f"{', '.join(FIGURE_FORMATS)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format=suffix, dpi=DPI, bbox_inches="tight" if tight else None)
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


# ----------------------------------------------------------------------------------- surfaces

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


# ----------------------------------------------------------------------------------- angle

def angle_figure(signals, theta_d: float = math.pi / 3, *, title: str | None = None,
                 title_prefix: str = "") -> Figure:
    """theta(t) against theta_d (dashed), the paper's Fig. 5(c)/7(c), with e(t) = theta - theta_d
    below on a log scale (|e|, which shows the late, small differences)."""
    time = _time(signals)
    theta = _signal(signals, "theta")
    figure = _new_figure(figsize=(6.4, 4.8))
    top, bottom = figure.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    top.plot(time, theta, color="tab:blue", lw=1.4, label=r"$\theta(t)$")
    top.axhline(theta_d, color="tab:red", ls="--", lw=1.2,
                label=rf"$\theta_d$ = {theta_d:.4g} rad")
    top.set_ylabel(r"$\theta(t)$ [rad]")
    low, high = top.get_ylim()
    top.set_ylim(low, high + 0.22 * (high - low))  # room for the legend above the curves
    top.legend(loc="upper right", ncol=2)
    top.grid(alpha=0.3)
    error = np.abs(theta - theta_d)
    bottom.semilogy(time, np.where(error > 0, error, np.nan), color="tab:blue", lw=1.0)
    bottom.set_ylabel(r"$|\theta-\theta_d|$ [rad]")
    bottom.set_xlabel("t [s]")
    bottom.grid(alpha=0.3, which="major")
    bottom.grid(alpha=0.12, which="minor")
    decade_log_axis(bottom)
    if len(time) > 1 and time[-1] > time[0]:
        bottom.set_xlim(time[0], time[-1])
    top.set_title(title or _title(title_prefix, r"hub angle $\theta(t)$"))
    figure.tight_layout()
    return figure


# ----------------------------------------------------------------------------------- channels

def channels_figure(signals, *, title: str | None = None, title_prefix: str = "",
                    mark_failure: bool = True, full_range: bool = False) -> Figure:
    """Per channel (rows 1-3) the command u (blue), the ideal input v (red) and the actuator
    output tau (black), as the paper's Figs. 6 and 8; a dotted line marks the failure time
    (first drop of the effectiveness). Channels without any column are left out.

    The commands jump at t = 0 (one-sample peaks of -30 ... -45 N m in the paper's run), which
    would squash the rest of the curves: unless ``full_range``, the y range is that of
    t >= t_0 + 1 % of the run and a note gives the off-scale start peak."""
    time = _time(signals)
    present = [(spec, cols) for spec in CHANNELS
               if any((cols := _channel_columns(signals, spec[0]))[k] for k in ("u", "v", "tau"))]
    if not present:
        raise KeyError("the signals have no command, ideal-input or actuator-output column")
    figure = _new_figure(figsize=(7.6, 2.2 * len(present) + 0.6))
    axes = np.atleast_1d(figure.subplots(len(present), 1, sharex=True))
    for ax, ((name, unit, i, text), cols) in zip(axes, present):
        for key, color, lw, label in (("u", _U_COLOR, 1.0, f"$u_{i}$"),
                                      ("v", _V_COLOR, 1.0, f"$v_{i}$"),
                                      ("tau", _TAU_COLOR, 1.2, rf"$\tau_{i}$")):
            if cols[key] is not None:
                ax.plot(time, np.asarray(signals[cols[key]], dtype=float), color=color, lw=lw,
                        label=label)
        failure = _failure_time(signals, cols["effectiveness"]) if mark_failure else None
        if failure is not None:
            ax.axvline(failure, color="0.45", ls=":", lw=1.0)
            ax.annotate(f"failure {failure:g} s", (failure, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(3, -3), textcoords="offset points", va="top", fontsize=8,
                        color="0.35")
        if not full_range:
            _clip_start_peaks(ax, time, [np.asarray(signals[cols[k]], dtype=float)
                                         for k in ("u", "v", "tau") if cols[k] is not None], unit)
        ax.set_ylabel(rf"$\tau_{i}$ ({text}) [{unit}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=9, frameon=False)
    axes[-1].set_xlabel("t [s]")
    if len(time) > 1 and time[-1] > time[0]:
        axes[-1].set_xlim(time[0], time[-1])
    axes[0].set_title(title or _title(title_prefix, r"control inputs: law $u$, ideal input $v$, "
                                                    r"actuator output $\tau$"))
    figure.tight_layout()
    return figure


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


# ----------------------------------------------------------------------------------- estimates

def has_estimates(signals) -> bool:
    """True when ``signals`` holds an adaptive estimate qhat[i] or Qhat[i] (the AdaptiveFTC)."""
    return any(find_column(signals, f"{kind}[{i}]") is not None
               for kind in ("qhat", "Qhat") for i in (1, 2, 3))


def estimates_figure(signals, *, title: str | None = None, title_prefix: str = "") -> Figure:
    """The adaptive estimates of the paper's law (34)-(35), one row per channel i = 1, 2, 3:
    left qhat_i(t) [1], the estimate of 1/varsigma_i, with the true 1/varsigma_i(t) of the
    actuator (dashed, from its ``effectiveness[i]``) when recorded; right Qhat_i(t), the
    estimate of the composite-disturbance bound, in the unit of channel i. A dotted line marks
    the failure time."""
    if not has_estimates(signals):
        raise KeyError("the signals have no adaptive estimate qhat[i] or Qhat[i] (only the "
                       "AdaptiveFTC controller outputs them)")
    time = _time(signals)
    figure = _new_figure(figsize=(11.0, 7.4))
    axes = figure.subplots(3, 2, sharex=True)
    for row, (name, unit, i, text) in enumerate(CHANNELS):
        left, right = axes[row]
        qhat = _signal(signals, f"qhat[{i}]", required=False)
        effectiveness_column = _channel_columns(signals, name)["effectiveness"]
        if qhat is not None:
            left.plot(time, qhat, color="tab:blue", lw=1.4, label=rf"$\hat q_{i}$")
        if effectiveness_column is not None:
            effectiveness = np.asarray(signals[effectiveness_column], dtype=float)
            with np.errstate(divide="ignore"):
                left.plot(time, 1.0 / effectiveness, color="black", ls="--", lw=1.1,
                          label=rf"$1/\varsigma_{i}(t)$ (actuator)")
        left.set_ylabel(rf"$\hat q_{i}$ ({text}) [1]")
        Qhat = _signal(signals, f"Qhat[{i}]", required=False)
        if Qhat is not None:
            right.plot(time, Qhat, color="tab:red", lw=1.4, label=rf"$\hat Q_{{{i}m}}$")
        right.set_ylabel(rf"$\hat Q_{{{i}m}}$ ({text}) [{unit}]")
        right.ticklabel_format(axis="y", style="plain", useOffset=False)
        failure = _failure_time(signals, effectiveness_column)
        for ax in (left, right):
            ax.grid(alpha=0.3)
            if failure is not None:
                ax.axvline(failure, color="0.45", ls=":", lw=1.0)
        if len(left.lines) > 1:  # the estimate and its true value
            left.legend(loc="best", fontsize=9, framealpha=0.85)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    if len(time) > 1 and time[-1] > time[0]:
        axes[-1, 0].set_xlim(time[0], time[-1])
    axes[0, 0].set_title(r"$\hat q_i$: estimate of $1/\varsigma_i$, law (34)", fontsize=11)
    axes[0, 1].set_title(r"$\hat Q_{im}$: estimate of the disturbance bound, law (35)",
                         fontsize=11)
    figure.suptitle(title or _title(title_prefix, "adaptive estimates"), fontsize=13)
    figure.tight_layout()
    return figure


# ----------------------------------------------------------------------------------- energy

def energy_figure(signals, *, title: str | None = None, title_prefix: str = "") -> Figure:
    """The arm's discrete total energy E(t) [J] (the plant's ``energy`` output; log scale when it
    spans more than a decade) and,
    when recorded, the power of the boundary forces P(t) = dE/dt [W] (``boundary_power``)."""
    energy = _signal(signals, "energy")
    power = _signal(signals, "boundary_power", required=False)
    time = _time(signals)
    figure = _new_figure(figsize=(7.6, 5.6 if power is not None else 3.8))
    axes = np.atleast_1d(figure.subplots(2 if power is not None else 1, 1, sharex=True))
    positive = energy[np.isfinite(energy) & (energy > 0)]
    if positive.size and positive.max() > 10.0 * positive.min():  # decays: log scale
        axes[0].semilogy(time, np.where(energy > 0, energy, np.nan), color="tab:blue", lw=1.3)
        decade_log_axis(axes[0])
        axes[0].grid(alpha=0.12, which="minor")
    else:  # within a decade (the free arm): linear
        axes[0].plot(time, energy, color="tab:blue", lw=1.3)
    axes[0].set_ylabel(r"energy $E(t)$ [J]")
    axes[0].grid(alpha=0.3, which="major")
    if power is not None:
        axes[1].plot(time, power, color="tab:red", lw=0.9)
        axes[1].axhline(0.0, color="0.4", lw=0.7)
        axes[1].set_ylabel(r"boundary power $P(t)=\dot E$ [W]")
        axes[1].grid(alpha=0.3)
        _clip_start_peaks(axes[1], time, [power], "W")
    axes[-1].set_xlabel("t [s]")
    if len(time) > 1 and time[-1] > time[0]:
        axes[-1].set_xlim(time[0], time[-1])
    axes[0].set_title(title or _title(title_prefix, "energy of the arm"))
    figure.tight_layout()
    return figure


# ----------------------------------------------------------------------------------- one run

def run_figures(signals, profiles, theta_d: float = math.pi / 3, title_prefix: str = "", *,
                length: float = 1.0, profile_indices: dict | None = None,
                max_rows: int = 200) -> dict:
    """The figures the data of one run can make: key (of
    :data:`~orchestration.runfiles.FIGURE_NAMES`) -> a function that builds that Figure.

    gamma, alpha (when ``profiles`` has them), theta (when the signals have ``theta``),
    channels (actuator outputs), estimates (qhat/Qhat of the adaptive law), energy (the arm's
    ``energy``). ``profile_indices``: column -> element indices j
    (``SimulationResult.profile_positions``); ``length``: arm length s [m].
    """
    makers = {}
    for base in ("gamma", "alpha"):
        column = find_column(profiles, base) if profiles is not None else None
        if column is not None and len(profiles):
            makers[base] = functools.partial(
                surface_figure, profiles, column, length=length, max_rows=max_rows,
                indices=(profile_indices or {}).get(column), title_prefix=title_prefix)
    if signals is None or not len(signals):
        return makers
    for key, present, make in (
            ("theta", find_column(signals, "theta") is not None,
             functools.partial(angle_figure, signals, theta_d)),
            ("channels", has_channels(signals), functools.partial(channels_figure, signals)),
            ("estimates", has_estimates(signals), functools.partial(estimates_figure, signals)),
            ("energy", find_column(signals, "energy") is not None,
             functools.partial(energy_figure, signals))):
        if present:
            makers[key] = functools.partial(make, title_prefix=title_prefix)
    return makers


def save_figure(figure: Figure, path, key: str | None = None) -> Path:
    """Write ``figure`` to ``path`` (format by its suffix: png, pdf, svg) and free it; ``key``
    of a run figure (the surfaces are cropped to their content)."""
    return _save(figure, Path(path), tight=key in ("gamma", "alpha"))


def write_run_figures(signals, profiles, out_dir, theta_d: float = math.pi / 3,
                      title_prefix: str = "", *, length: float = 1.0,
                      profile_indices: dict | None = None, max_rows: int = 200,
                      figure_format: str = FIGURE_FORMATS[0]) -> list[Path]:
    """Write the figures of one run (:func:`run_figures`) into ``out_dir`` as
    ``<FIGURE_NAMES[key]>.<figure_format>`` (gamma_surface, alpha_surface, theta, channels,
    estimates, energy; png, pdf or svg) and return their paths. What the data cannot make is
    left out without error."""
    suffix = _check_format(figure_format)
    makers = run_figures(signals, profiles, theta_d, title_prefix, length=length,
                         profile_indices=profile_indices, max_rows=max_rows)
    return [save_figure(make(), Path(out_dir) / f"{FIGURE_NAMES[key]}.{suffix}", key)
            for key, make in makers.items()]


def result_run_figures(result, title_prefix: str | None = None,
                       parameters: dict | None = None) -> dict:
    """:func:`run_figures` of a :class:`SimulationResult`: theta_d and the arm length s are
    taken from ``parameters`` (default ``result.parameters``; ``theta_d``, ``arm_length``;
    defaults pi/3 and 1 m), the profile positions from ``result.profile_positions``, the
    title prefix defaults to the system's name."""
    parameters = result.parameters if parameters is None else parameters
    return run_figures(
        result.signals, result.profiles,
        theta_d=float(parameter_value(parameters, "theta_d", math.pi / 3)),
        title_prefix=result.system if title_prefix is None else title_prefix,
        length=float(parameter_value(parameters, "arm_length", 1.0)),
        profile_indices=result.profile_positions)


def result_figures(result, out_dir, title_prefix: str | None = None,
                   parameters: dict | None = None, *,
                   figure_format: str = FIGURE_FORMATS[0]) -> list[Path]:
    """Write the figures of a :class:`SimulationResult` (:func:`result_run_figures`) into
    ``out_dir`` in ``figure_format``, as :func:`write_run_figures` does."""
    suffix = _check_format(figure_format)
    return [save_figure(make(), Path(out_dir) / f"{FIGURE_NAMES[key]}.{suffix}", key)
            for key, make in result_run_figures(result, title_prefix, parameters).items()]


# ----------------------------------------------------------------------------------- comparison

def _rms(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(finite ** 2))) if finite.size else float("nan")


def moving_rms(time: np.ndarray, values: np.ndarray, window: float) -> np.ndarray:
    """Centred moving RMS of ``values`` over ``window`` seconds (samples taken as evenly
    spaced at the median interval; the window shrinks at both ends)."""
    values = np.asarray(values, dtype=float)
    if values.size < 2:
        return np.abs(values)
    dt = float(np.median(np.diff(time)))
    width = max(1, int(round(window / dt))) if dt > 0 else 1
    # no wider than the record: np.convolve(mode="same") returns the longer operand's length
    kernel = np.ones(min(width, values.size))
    squares = np.convolve(np.nan_to_num(values) ** 2, kernel, mode="same")
    counts = np.convolve(np.ones_like(values), kernel, mode="same")
    return np.sqrt(squares / counts)


def _zoom_inset(ax, lows, highs, zoom: float, t1: float):
    inset = ax.inset_axes([0.42, 0.5, 0.55, 0.45])
    pad = 0.08 * (max(highs) - min(lows)) or 1e-12
    inset.set_xlim(zoom, t1)
    inset.set_ylim(min(lows) - pad, max(highs) + pad)
    inset.tick_params(labelsize=7)
    inset.grid(alpha=0.3)
    inset.set_title(f"t ≥ {zoom:g} s", fontsize=8, pad=2)
    return inset


def build_comparison_figure(runs: dict, theta_d: float = math.pi / 3, *, title: str | None = None,
                            zoom_from: float | None = None, rms_window: float = 0.5) -> Figure:
    """Runs side by side on shared axes (first run blue solid, second red dashed, ...):

    top row     |theta - theta_d| (log scale); tip deflection gamma(s,t) [m] and tip rotation
                alpha(s,t) [rad], each with an inset zoomed on t >= ``zoom_from``
    bottom row  (when a run has actuator outputs) |tau_i| per channel as a moving RMS over
                ``rms_window`` seconds, log scale

    ``zoom_from`` defaults to half the run; the legends give each run's RMS over t >= zoom_from
    (the paper's Section 4: compare closed-loop runs by theta, RMS and peak values).
    """
    if not runs:
        raise ValueError("no run to compare")
    runs = {str(label): signals for label, signals in runs.items()}
    ends = [(_time(s)[0], _time(s)[-1]) for s in runs.values() if len(s)]
    t0 = min(a for a, _ in ends) if ends else 0.0
    t1 = max(b for _, b in ends) if ends else 1.0
    zoom = 0.5 * (t0 + t1) if zoom_from is None else float(zoom_from)
    any_channels = any(has_channels(s) for s in runs.values())

    nrows = 2 if any_channels else 1
    figure = _new_figure(figsize=(15.0, 4.6 * nrows + 0.6))
    axes = np.atleast_2d(figure.subplots(nrows, 3, sharex=True))
    # (kind, variable, axes, y label)
    panels = [("error", "theta", axes[0, 0], r"$|\theta(t)-\theta_d|$ [rad]"),
              ("zoom", "gamma_tip", axes[0, 1], r"tip deflection $\gamma(s,t)$ [m]"),
              ("zoom", "alpha_tip", axes[0, 2], r"tip rotation $\alpha(s,t)$ [rad]")]
    if any_channels:
        panels += [("rms", name, axes[1, i - 1],
                    rf"$|\tau_{i}|$ ({text}), {rms_window:g} s moving RMS [{unit}]")
                   for name, unit, i, text in CHANNELS]

    for kind, variable, ax, ylabel in panels:
        unit = ylabel.rsplit("[", 1)[-1].rstrip("]")  # the panel's unit, for the legend
        late_curves = []
        for k, (label, signals) in enumerate(runs.items()):
            color, ls = _RUN_STYLES[k % len(_RUN_STYLES)]
            if kind == "rms":
                column = _channel_columns(signals, variable)["tau"]
                y = None if column is None else np.asarray(signals[column], dtype=float)
            else:
                y = _signal(signals, variable, required=False)
            if y is None:
                continue
            t = _time(signals)
            late = t >= zoom
            if kind == "error":
                y = np.abs(y - theta_d)
                ax.semilogy(t, np.where(y > 0, y, np.nan), color=color, ls=ls, lw=1.0,
                            label=f"{label}: RMS t≥{zoom:g} s {_rms(y[late]):.2e} rad")
            elif kind == "rms":
                level = moving_rms(t, y, rms_window)
                # the peak as the metrics define it: after the start transient's jump
                after_start = y[t >= t[0] + START_TRANSIENT_S - 1e-9]
                peak = float(np.nanmax(np.abs(after_start))) if after_start.size else math.nan
                ax.semilogy(t, np.where(level > 0, level, np.nan), color=color, ls=ls, lw=1.2,
                            label=f"{label}: RMS t≥{zoom:g} s {_rms(y[late]):.3g} {unit}, "
                                  f"peak t≥{START_TRANSIENT_S:g} s {peak:.3g} {unit}")
            else:
                ax.plot(t, y, color=color, ls=ls, lw=1.0,
                        label=f"{label}: RMS t≥{zoom:g} s {_rms(y[late]):.2e} {unit}")
                if late.any():
                    late_curves.append((t[late], y[late], color, ls))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="major")
        if not ax.lines:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes,
                    color="0.5")
            continue
        if kind != "zoom":
            decade_log_axis(ax)
            ax.grid(alpha=0.12, which="minor")
        # above the axes, off the curves
        ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.01), borderaxespad=0.0, fontsize=8,
                  frameon=False)
        if late_curves:
            inset = _zoom_inset(ax, [np.nanmin(c[1]) for c in late_curves],
                                [np.nanmax(c[1]) for c in late_curves], zoom, t1)
            for t, y, color, ls in late_curves:
                inset.plot(t, y, color=color, ls=ls, lw=0.9)
            ax.indicate_inset_zoom(inset, edgecolor="0.5")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    if t1 > t0:
        axes[0, 0].set_xlim(t0, t1)
    figure.suptitle(title or "comparison: " + " vs ".join(runs), fontsize=13)
    figure.tight_layout()
    return figure


def comparison_figure(runs: dict, out_path, theta_d: float = math.pi / 3, *,
                      title: str | None = None, zoom_from: float | None = None,
                      rms_window: float = 0.5) -> Path:
    """Write :func:`build_comparison_figure` of ``runs`` (label -> signals) to ``out_path``
    (PNG, PDF or SVG by its suffix) and return the path."""
    figure = build_comparison_figure(runs, theta_d, title=title, zoom_from=zoom_from,
                                     rms_window=rms_window)
    return _save(figure, Path(out_path))


# ----------------------------------------------------------------------------------- sweeps

_SYSTEM_LABELS = {"paper": "proposed (paper)", "baseline": "baseline"}
#: the unit of a metric is the last word of its name (orchestration.metrics.compute_metrics)
_METRIC_UNITS = {"rad": "rad", "m": "m", "s": "s"}


def _as_float(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def metric_label(metric: str) -> str:
    """A readable axis label of a metric name: its words, the unit of its last word in
    brackets (``max_abs_error_last_half_rad`` -> ``max abs error, last half [rad]``)."""
    words = metric.split("_")
    unit = _METRIC_UNITS.get(words[-1]) if len(words) > 1 else None
    if unit:
        words = words[:-1]
    text = " ".join(words).replace(" last half", ", last half")
    return f"{text} [{unit}]" if unit else text


def sweep_labels(spec, fmu_dir=None) -> dict[str, str]:
    """parameter name -> axis label ``description [unit]`` and the name, read from the model
    descriptions of the SPEC's first system (a ``[replace]``d component: its replacement's).
    {} where they cannot be read (e.g. the FMUs are not built): the figures then show names."""
    import textwrap

    from fmpy import read_model_description

    from .api import DEFAULT_FMU_DIR, loaded_system
    from .checks import load_model_descriptions
    from .systems import BUILTIN, builtin_system

    first = spec.systems[0]
    try:
        if first in BUILTIN:  # the FMUs as built (none built here: missing ones are skipped)
            system = builtin_system(first, fmu_dir or DEFAULT_FMU_DIR, spec.stop_time)
            descriptions, _ = load_model_descriptions(system)
        else:
            path = Path(first) if Path(first).is_absolute() else spec.base_dir / first
            with loaded_system(path, **spec.reading) as system:
                descriptions, _ = load_model_descriptions(system)
        for component, path in spec.replace.items():
            descriptions[component] = read_model_description(str(path), validate=False)
    except Exception:  # labels are a courtesy: never fail a sweep's figures over them
        return {}
    labels = {}
    for name in spec.parameter_names:
        component, _, variable = name.partition(".")
        md = descriptions.get(component)
        own = spec.map.get(name, variable)  # a replacement's own name (SPEC [map])
        found = next((v for v in md.modelVariables if v.name == own), None) if md else None
        if found is None or not found.description:
            continue
        text = found.description
        if found.unit and not text.rstrip().endswith("]"):
            text += f" [{found.unit}]"
        labels[name] = "\n".join(textwrap.wrap(text, 48)) + f"\n({name})"
    return labels


def _failed_marks(ax, xs, ys, label: str = "failed or diverged", **transform) -> None:
    """Failed points as red crosses of their own (no colour of the scale), legend 'failed'."""
    ax.plot(xs, ys, linestyle="none", marker="X", markersize=10, color="tab:red",
            markeredgecolor="white", markeredgewidth=0.8, label=label, zorder=5, **transform)


def sweep_figure(rows: list[dict], metric: str, x: str, y: str | None = None,
                 systems: list[str] | None = None, *, title: str | None = None,
                 labels: dict[str, str] | None = None) -> Figure:
    """A heat map of ``metric`` over parameters ``x``, ``y`` (a line plot over ``x`` when ``y``
    is None), one panel per system side by side on a common colour scale. Rows of other
    parameters at the same (x, y) are reduced to their worst (largest) value. Failed and
    diverged runs are left out of the colour scale and the values: a grey cell with a red cross
    (heat map, scattered samples), a red cross on the x axis (line plot), in the legend as
    'failed or diverged'. ``labels``: axis label per parameter (:func:`sweep_labels`), default
    the names. Rows as from :func:`orchestration.sweep.read_table`."""
    labels = labels or {}
    systems = systems or list(dict.fromkeys(r["system"] for r in rows))
    by_system = {s: [r for r in rows if r["system"] == s] for s in systems}
    label = {s: _SYSTEM_LABELS.get(s, Path(s).stem) for s in systems}
    any_failed = any(r["status"] != "ok" for r in rows)

    def reduced(subset, keys):
        """(key values) -> (worst metric over the ok rows or nan, any failed)."""
        cells: dict = {}
        for r in subset:
            key = tuple(_as_float(r.get(k)) for k in keys)
            value, failed = cells.get(key, (math.nan, False))
            if r["status"] == "ok":
                v = _as_float(r.get(metric))
                value = v if math.isnan(value) else max(value, v)
            else:
                failed = True
            cells[key] = (value, failed)
        return cells

    if y is None:
        return _sweep_lines(systems, {s: reduced(by_system[s], [x]) for s in systems}, rows,
                            metric, x, label, labels, title)

    grids = {s: reduced(by_system[s], [x, y]) for s in systems}
    values = [v for g in grids.values() for v, _ in g.values() if math.isfinite(v)]
    norm = None
    if values:
        low, high = min(values), max(values)
        if low > 0 and high / low > 20:
            norm = colors.LogNorm(low, high)
        else:
            norm = colors.Normalize(low, high if high > low else low + 1e-12)
    figure = _new_figure(figsize=(5.2 * len(systems) + 1.6, 5.4), layout="constrained")
    axes = figure.subplots(1, len(systems), squeeze=False)[0]
    image = None
    for ax, s in zip(axes, systems):
        cells = grids[s]
        xs = sorted({k[0] for k in cells})
        ys = sorted({k[1] for k in cells})
        if len(cells) == len(xs) * len(ys):  # a grid: one cell per (x, y), axes by index
            data = np.full((len(ys), len(xs)), np.nan)
            for (kx, ky), (value, failed) in cells.items():
                data[ys.index(ky), xs.index(kx)] = value
            image = ax.imshow(np.ma.masked_invalid(data), origin="lower", aspect="auto",
                              norm=norm, cmap="viridis")
            bad = [(xs.index(kx), ys.index(ky)) for (kx, ky), (_, f) in cells.items() if f]
            for (kx, ky), (value, failed) in cells.items():
                if not failed and len(xs) * len(ys) <= 64 and math.isfinite(value):
                    ax.text(xs.index(kx), ys.index(ky), f"{value:.2g}", ha="center",
                            va="center", fontsize=7,
                            color="white" if norm(value) < 0.5 else "black")
            ax.set_xticks(range(len(xs)), [f"{v:.3g}" for v in xs],
                          rotation=45 if len(xs) > 6 else 0)
            ax.set_yticks(range(len(ys)), [f"{v:.3g}" for v in ys])
        else:  # scattered samples
            ok = [(k, v) for k, (v, f) in cells.items() if math.isfinite(v)]
            bad = [k for k, (v, f) in cells.items() if f and not math.isfinite(v)]
            if ok:
                image = ax.scatter([k[0] for k, _ in ok], [k[1] for k, _ in ok],
                                   c=[v for _, v in ok], norm=norm, cmap="viridis", s=40)
        if bad:
            _failed_marks(ax, [k[0] for k in bad], [k[1] for k in bad])
        ax.set_facecolor("0.85")  # cells without a value (failed runs)
        ax.set_xlabel(labels.get(x, x), fontsize=9)
        ax.set_ylabel(labels.get(y, y), fontsize=9)
        ax.set_title(label[s])
    if image is not None:
        figure.colorbar(image, ax=list(axes), label=metric_label(metric), shrink=0.9)
    if any_failed:
        figure.legend(handles=[h for ax in axes for h in ax.get_lines()
                               if h.get_label() == "failed or diverged"][:1],
                      loc="outside lower right", fontsize=9, frameon=False)
    figure.suptitle(title or metric_label(metric))
    return figure


def _sweep_lines(systems, cells_of, rows, metric, x, label, labels, title) -> Figure:
    """The line plot of :func:`sweep_figure` (one parameter)."""
    from matplotlib.transforms import blended_transform_factory

    figure = _new_figure(figsize=(7.4, 4.8), layout="constrained")
    ax = figure.add_subplot()
    on_axis = blended_transform_factory(ax.transData, ax.transAxes)
    for s in systems:
        cells = cells_of[s]
        keys = sorted(cells)
        values = np.array([cells[k][0] for k in keys])
        line, = ax.plot([k[0] for k in keys], values, "o-", label=label[s])
        bad = [k[0] for k in keys if cells[k][1]]
        if bad:  # on the x axis (axes coordinates), not at a value of the metric
            ax.plot(bad, [0.0] * len(bad), linestyle="none", marker="X", markersize=10,
                    color=line.get_color(), markeredgecolor="tab:red", clip_on=False,
                    transform=on_axis, label=f"{label[s]}: failed or diverged", zorder=5)
    ax.set_xlabel(labels.get(x, x), fontsize=9)
    ax.set_ylabel(metric_label(metric))
    values = [_as_float(r.get(metric)) for r in rows if r["status"] == "ok"]
    positive = [v for v in values if v > 0 and math.isfinite(v)]
    if positive and len(positive) == len(values) and max(positive) / min(positive) > 20:
        ax.set_yscale("log")
        decade_log_axis(ax)
    else:
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3), useMathText=True)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", framealpha=0.85, fontsize=9)
    ax.set_title(title or metric_label(metric))
    return figure


def write_sweep_figures(spec, table: Path | str, out_dir: Path | str,
                        metrics: list[str] | None = None, *, fmu_dir=None,
                        figure_format: str = FIGURE_FORMATS[0]) -> list[Path]:
    """One figure per metric of the SPEC (or ``metrics``): ``<metric>.<figure_format>`` in
    ``out_dir``; axes labelled from the model descriptions (:func:`sweep_labels`, the FMUs in
    ``fmu_dir``)."""
    from .stopping import DeferredInterrupt
    from .sweep import read_table

    suffix = _check_format(figure_format)
    rows = read_table(table)
    names = spec.parameter_names
    x = spec.figure_x or names[0]
    y = spec.figure_y or next((n for n in names if n != x), None)
    if not rows:
        return []
    labels = sweep_labels(spec, fmu_dir)
    files = []
    with DeferredInterrupt() as interrupt:  # Ctrl-C: KeyboardInterrupt between the figures
        for metric in metrics or spec.metrics:
            interrupt.checkpoint()
            others = [n for n in names if n not in (x, y)]
            figure = sweep_figure(rows, metric, x, y, spec.systems, labels=labels,
                                  title=f"{spec.name}: {metric_label(metric)}" + (
                                      f" (worst over {', '.join(others)})" if others else ""))
            files.append(_save(figure, Path(out_dir) / f"{metric}.{suffix}"))
    return files


# ----------------------------------------------------------------------------------- files

def load_run(run_dir) -> tuple[np.ndarray, np.ndarray | None]:
    """(signals, profiles) read from ``run_dir``/signals.csv and profiles.csv (None if absent)."""
    from fmpy.util import read_csv

    run_dir = Path(run_dir)
    signals = read_csv(str(run_dir / SIGNALS_FILE))
    profiles_path = run_dir / PROFILES_FILE
    profiles = read_csv(str(profiles_path)) if profiles_path.exists() else None
    return signals, profiles


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m orchestration.figures",
                                     description="figures of recorded runs (signals.csv, profiles.csv)")
    parser.add_argument("runs", nargs="*", type=Path, help="run folders: write their figures there")
    parser.add_argument("--theta-d", type=float, default=math.pi / 3, help="theta_d [rad]")
    parser.add_argument("--length", type=float, default=1.0, help="arm length s [m]")
    parser.add_argument("--compare", nargs="+", metavar="LABEL=DIR",
                        help="runs to compare, e.g. proposed=out/paper baseline=out/baseline")
    parser.add_argument("--out", type=Path, default=Path("comparison.png"),
                        help="comparison figure file, .png, .pdf or .svg (default: comparison.png)")
    add_figure_format_option(parser)
    args = parser.parse_args(argv)
    for run_dir in args.runs:
        signals, profiles = load_run(run_dir)
        try:
            with hold_folder(run_dir, task="figures"):
                written = write_run_figures(signals, profiles, run_dir, args.theta_d,
                                            title_prefix=run_dir.name, length=args.length,
                                            figure_format=args.figure_format)
                record_files(run_dir, [path.name for path in written])  # a run's own files
        except OutputFolderError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        for path in written:
            print(path)
    if args.compare:
        runs = {}
        for item in args.compare:
            label, _, folder = item.partition("=")
            if not folder:
                label, folder = Path(item).name, item
            runs[label] = load_run(folder)[0]
        try:
            print(comparison_figure(runs, args.out, args.theta_d))
        except ValueError as error:  # --out of another format
            print(f"error: --out: {error}", file=sys.stderr)
            return 2
    if not args.runs and not args.compare:
        parser.print_usage()
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
