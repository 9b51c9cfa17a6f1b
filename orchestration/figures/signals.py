"""The figures of a run's signals: the hub angle (Figs. 5c, 7c), the control inputs per channel
(Figs. 6, 8), the adaptive estimates and the arm's energy."""

from __future__ import annotations


import numpy as np
from matplotlib.figure import Figure

from ..results.metrics import find_column
from ..system.defaults import THETA_D
from .common import (CHANNELS, _channel_columns, _clip_start_peaks, _failure_time, _new_figure,
                     _signal, _time, _title, decade_log_axis)

#: colours of the paper's Figs. 6 and 8: law u blue, ideal input v red, actuator output tau black
_U_COLOR, _V_COLOR, _TAU_COLOR = "tab:blue", "tab:red", "black"


def angle_figure(signals, theta_d: float = THETA_D, *, title: str | None = None,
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
