"""Runs compared on shared axes: |theta - theta_d|, the tip deflection and rotation, and the
actuator outputs as a moving RMS."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..results.metrics import START_TRANSIENT_S
from ..system.defaults import THETA_D
from .common import CHANNELS, _channel_columns, _new_figure, _save, _signal, _time, decade_log_axis
from .common import has_channels

#: colours of the runs in a comparison, in the order given
_RUN_STYLES = (("tab:blue", "-"), ("tab:red", "--"), ("tab:green", "-."), ("tab:purple", ":"),
               ("tab:orange", "-"), ("tab:brown", "--"))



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


def build_comparison_figure(runs: dict, theta_d: float = THETA_D, *, title: str | None = None,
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
        _comparison_panel(ax, kind, variable, ylabel, runs, theta_d, zoom, t1, rms_window)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    if t1 > t0:
        axes[0, 0].set_xlim(t0, t1)
    figure.suptitle(title or "comparison: " + " vs ".join(runs), fontsize=13)
    figure.tight_layout()
    return figure


def _comparison_panel(ax, kind: str, variable: str, ylabel: str, runs: dict, theta_d: float,
                      zoom: float, t1: float, rms_window: float) -> None:
    """One panel of :func:`build_comparison_figure`: ``kind`` "error" (|theta - theta_d|),
    "zoom" (a signal with its inset from ``zoom``) or "rms" (|tau_i| as a moving RMS)."""
    unit = ylabel.rsplit("[", 1)[-1].rstrip("]")  # the panel's unit, for the legend
    late_curves = []
    for k, (label, signals) in enumerate(runs.items()):
        if kind == "rms":
            column = _channel_columns(signals, variable)["tau"]
            y = None if column is None else np.asarray(signals[column], dtype=float)
        else:
            y = _signal(signals, variable, required=False)
        if y is None:
            continue
        late = _run_curve(ax, kind, label, _time(signals), y, _RUN_STYLES[k % len(_RUN_STYLES)],
                          theta_d, zoom, unit, rms_window)
        if late is not None:
            late_curves.append(late)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="major")
    if not ax.lines:
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes,
                color="0.5")
        return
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


def _run_curve(ax, kind: str, label: str, t: np.ndarray, y: np.ndarray, style: tuple,
               theta_d: float, zoom: float, unit: str, rms_window: float):
    """One run's curve in a comparison panel, its RMS (and peak) from ``zoom`` in the legend;
    returns its late part (t, y, colour, line style) for a "zoom" panel's inset, else None."""
    color, ls = style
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
            return t[late], y[late], color, ls
    return None


def comparison_figure(runs: dict, out_path, theta_d: float = THETA_D, *,
                      title: str | None = None, zoom_from: float | None = None,
                      rms_window: float = 0.5) -> Path:
    """Write :func:`build_comparison_figure` of ``runs`` (label -> signals) to ``out_path``
    (PNG, PDF or SVG by its suffix) and return the path."""
    figure = build_comparison_figure(runs, theta_d, title=title, zoom_from=zoom_from,
                                     rms_window=rms_window)
    return _save(figure, Path(out_path))
