"""The generic figure of a system without the arm (``orchestration.system.arm``): every recorded
output over time, one panel per component, each axis labelled with the units it shows."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .common import _names, _new_figure, _time, _title

#: most curves one panel draws in colour with a legend entry each
LEGEND_MAX = 12


def output_columns(signals) -> dict[str, list[str]]:
    """component -> its recorded numeric columns ("component.variable"), in column order: Real,
    Integer, Enumeration and Boolean outputs; a String output is text, drawn by no axis."""
    panels: dict[str, list[str]] = {}
    for column in _names(signals):
        if column != "time" and np.asarray(signals[column]).dtype.kind in "biuf":
            panels.setdefault(column.partition(".")[0], []).append(column)
    return panels


def outputs_figure(signals, units: dict | None = None, *, title: str | None = None,
                   title_prefix: str = "") -> Figure:
    """Every recorded output of ``signals`` over time, one panel per component; ``units``:
    column -> (unit, ...) (``SimulationResult.units``: the blocks' declared units), shown in the
    legend per curve and on the panel's y axis ("1" for a unitless one, "-" when not known)."""
    units = units or {}
    time = _time(signals)
    panels = output_columns(signals)
    figure = _new_figure(figsize=(8.0, 1.2 + 2.3 * max(1, len(panels))))
    axes = np.atleast_1d(figure.subplots(max(1, len(panels)), 1, sharex=True, squeeze=False)[:, 0])
    for ax, (component, columns) in zip(axes, panels.items()):
        shown = []
        for column in columns:
            unit = _unit(units, column)
            shown.append(unit)
            ax.plot(time, np.asarray(signals[column], dtype=float), lw=1.1,
                    label=f"{column.partition('.')[2]} [{unit}]")
        ax.set_ylabel(f"{component} [{', '.join(dict.fromkeys(shown))}]")
        ax.grid(alpha=0.3)
        if len(columns) <= LEGEND_MAX:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small",
                      frameon=False)
    axes[-1].set_xlabel("t [s]")
    if len(time) > 1 and time[-1] > time[0]:
        axes[-1].set_xlim(time[0], time[-1])
    axes[0].set_title(title or _title(title_prefix, "recorded outputs"))
    figure.tight_layout()
    return figure


def _unit(units: dict, column: str) -> str:
    entry = units.get(column)
    return (entry[0] or "1") if entry is not None else "-"
