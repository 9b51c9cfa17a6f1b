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
:func:`write_run_figures` and :func:`comparison_figure` write PNG files.

Command line: ``python -m orchestration.figures RUN_DIR [RUN_DIR ...]`` writes each run's
figures next to its CSV files; ``--compare proposed=DIR baseline=DIR --out FILE`` writes a
comparison figure.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

from .metrics import find_column, parameter_value
from .outlock import OutputFolderError, hold_folder
from .runfiles import FIGURE_FILES, PROFILES_FILE, SIGNALS_FILE, record_files

__all__ = [
    "CHANNELS", "DPI", "find_column", "has_channels", "surface_figure", "angle_figure",
    "channels_figure", "write_run_figures", "comparison_figure", "build_comparison_figure",
    "result_figures", "load_run", "moving_rms", "main",
]

DPI = 110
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
    """Write a PNG and free the figure. 2-D figures are laid out by ``tight_layout`` already;
    ``tight`` (a second draw) crops the 3-D ones, whose labels stick out of the axes box."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=DPI, bbox_inches="tight" if tight else None)
    figure.clear()
    return path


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
                   cmap: str = "jet", view: tuple[float, float] = (30.0, -60.0)) -> Figure:
    """3-D surface of a profile, gamma(p,t) [m] or alpha(p,t) [rad], as in the paper's Figs. 4, 5, 7.

    profiles     structured array: ``time`` and the array column of ``column_base``
    column_base  ``"gamma"`` / ``"alpha"`` (found by variable name) or a full column name
    length       arm length s [m]; indices: profile element indices j (default 0..N),
                 positions p_j = j*s/max(j)
    max_rows     time rows drawn at most (evenly subsampled, the last row always kept)
    """
    column = find_column(profiles, column_base)
    if column is None:
        raise KeyError(f"no profile column {column_base!r} (columns: {', '.join(_names(profiles))})")
    values = np.asarray(profiles[column], dtype=float)
    if values.ndim != 2:
        raise ValueError(f"profile column {column!r} has shape {values.shape}, expected (rows, N+1)")
    time = _time(profiles)
    rows = _subsample(len(time), max_rows)
    p = _positions(values.shape[1], indices, length)
    base = column.split(".", 1)[-1]
    symbol, unit = _PROFILE_LABELS.get(base, (base, "-"))

    figure = _new_figure(figsize=(6.4, 4.8))
    ax = figure.add_subplot(projection="3d")
    t_grid, p_grid = np.meshgrid(time[rows], p, indexing="ij")
    z = values[rows]
    ax.plot_surface(t_grid, p_grid, z, rcount=len(rows), ccount=len(p), cmap=cmap,
                    linewidth=0, antialiased=False, shade=True,
                    vmin=np.nanmin(z) if z.size else None, vmax=np.nanmax(z) if z.size else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("p [m]")
    ax.set_zlabel(f"${symbol}(p,t)$ [{unit}]")
    if len(time) > 1 and time[-1] > time[0]:
        ax.set_xlim(time[0], time[-1])
    if len(p) > 1 and p[-1] > p[0]:
        ax.set_ylim(p[0], p[-1])
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_box_aspect(None, zoom=0.88)
    what = {"gamma": "deflection", "alpha": "cross-section rotation"}.get(base, base)
    ax.set_title(title or _title(title_prefix, f"{what} ${symbol}(p,t)$"))
    return figure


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
    bottom.grid(alpha=0.3, which="both")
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


# ----------------------------------------------------------------------------------- one run

def write_run_figures(signals, profiles, out_dir, theta_d: float = math.pi / 3,
                      title_prefix: str = "", *, length: float = 1.0,
                      profile_indices: dict | None = None, max_rows: int = 200) -> list[Path]:
    """Write the figures of one run into ``out_dir`` and return their paths.

    gamma_surface.png, alpha_surface.png (when ``profiles`` has them), theta.png (when the
    signals have ``theta``), channels.png (when they have actuator outputs). What the data
    cannot make is left out without error. ``profile_indices``: column -> element indices j
    (``SimulationResult.profile_positions``); ``length``: arm length s [m].
    """
    out_dir = Path(out_dir)
    written: list[Path] = []
    for base in ("gamma", "alpha"):
        column = find_column(profiles, base) if profiles is not None else None
        if column is None or len(profiles) == 0:
            continue
        indices = (profile_indices or {}).get(column)
        figure = surface_figure(profiles, column, length=length, indices=indices,
                                max_rows=max_rows, title_prefix=title_prefix)
        written.append(_save(figure, out_dir / FIGURE_FILES[base], tight=True))
    if signals is not None and len(signals) and find_column(signals, "theta") is not None:
        written.append(_save(angle_figure(signals, theta_d, title_prefix=title_prefix),
                             out_dir / FIGURE_FILES["theta"]))
    if signals is not None and len(signals) and has_channels(signals):
        written.append(_save(channels_figure(signals, title_prefix=title_prefix),
                             out_dir / FIGURE_FILES["channels"]))
    return written


def result_figures(result, out_dir, title_prefix: str | None = None,
                   parameters: dict | None = None) -> list[Path]:
    """:func:`write_run_figures` for a :class:`SimulationResult`: theta_d and the arm length s
    are taken from ``parameters`` (default ``result.parameters``; ``theta_d``, ``arm_length``;
    defaults pi/3 and 1 m), the profile positions from ``result.profile_positions``."""
    parameters = result.parameters if parameters is None else parameters
    return write_run_figures(
        result.signals, result.profiles, out_dir,
        theta_d=float(parameter_value(parameters, "theta_d", math.pi / 3)),
        title_prefix=result.system if title_prefix is None else title_prefix,
        length=float(parameter_value(parameters, "arm_length", 1.0)),
        profile_indices=result.profile_positions)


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
    figure = _new_figure(figsize=(15.0, 4.3 * nrows + 0.4))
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
                peak = float(np.nanmax(np.abs(y))) if y.size else float("nan")
                ax.semilogy(t, np.where(level > 0, level, np.nan), color=color, ls=ls, lw=1.2,
                            label=f"{label}: RMS t≥{zoom:g} s {_rms(y[late]):.3g}, peak {peak:.3g}")
            else:
                ax.plot(t, y, color=color, ls=ls, lw=1.0,
                        label=f"{label}: RMS t≥{zoom:g} s {_rms(y[late]):.2e}")
                if late.any():
                    late_curves.append((t[late], y[late], color, ls))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        if not ax.lines:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes,
                    color="0.5")
            continue
        ax.legend(loc="upper right" if kind != "zoom" else "lower left", fontsize=8)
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
    (PNG) and return the path."""
    figure = build_comparison_figure(runs, theta_d, title=title, zoom_from=zoom_from,
                                     rms_window=rms_window)
    return _save(figure, Path(out_path))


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
                        help="comparison figure file (default: comparison.png)")
    args = parser.parse_args(argv)
    for run_dir in args.runs:
        signals, profiles = load_run(run_dir)
        try:
            with hold_folder(run_dir, task="figures"):
                written = write_run_figures(signals, profiles, run_dir, args.theta_d,
                                            title_prefix=run_dir.name, length=args.length)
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
        print(comparison_figure(runs, args.out, args.theta_d))
    if not args.runs and not args.compare:
        parser.print_usage()
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
