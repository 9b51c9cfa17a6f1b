"""The figures of a sweep: a heat map (two parameters) or a line plot (one) of a metric per
system, axes labelled from the model descriptions; written after a sweep (``session``) and
redrawn from a sweep's folder (``command``, ``timoshenko-cosim figures SWEEP_DIR``).

It draws with the run figures' helpers (``orchestration.figures.common``); matplotlib is
loaded only when this module is (the sweep imports it when it draws). Its public names are
also served by ``orchestration.figures`` (``sweep_figure``, ...), as before they moved here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import colors
from matplotlib.figure import Figure

from ..figures.common import _check_format, _new_figure, _save, decade_log_axis
from ..results.files import FIGURE_FORMATS

_SYSTEM_LABELS = {"paper": "proposed (paper)", "baseline": "baseline"}
#: the unit of a metric is the last word of its name (orchestration.results.metrics.compute_metrics)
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

    from ..system.checks import load_model_descriptions
    from ..system.defaults import FMU_DIR as DEFAULT_FMU_DIR, STOP_TIME
    from ..system.loading import loaded_system
    from ..system.builtin import BUILTIN, builtin_system

    first = spec.systems[0]
    try:
        if first in BUILTIN:  # the FMUs as built (none built here: missing ones are skipped)
            system = builtin_system(first, fmu_dir or DEFAULT_FMU_DIR,
                                    spec.stop_time or STOP_TIME)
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
    if y is None:
        return _sweep_lines(systems, {s: _reduced(by_system[s], [x], metric) for s in systems},
                            rows, metric, x, label, labels, title)

    grids = {s: _reduced(by_system[s], [x, y], metric) for s in systems}
    norm = _colour_scale([v for g in grids.values() for v, _ in g.values() if math.isfinite(v)])
    figure = _new_figure(figsize=(5.2 * len(systems) + 1.6, 5.4), layout="constrained")
    axes = figure.subplots(1, len(systems), squeeze=False)[0]
    image = None
    for ax, s in zip(axes, systems):
        cells = grids[s]
        xs = sorted({k[0] for k in cells})
        ys = sorted({k[1] for k in cells})
        if len(cells) == len(xs) * len(ys):  # a grid: one cell per (x, y), axes by index
            drawn, bad = _grid_panel(ax, cells, xs, ys, norm)
        else:
            drawn, bad = _scatter_panel(ax, cells, norm)
        image = drawn if drawn is not None else image
        if bad:
            _failed_marks(ax, [k[0] for k in bad], [k[1] for k in bad])
        ax.set_facecolor("0.85")  # cells without a value (failed runs)
        ax.set_xlabel(labels.get(x, x), fontsize=9)
        ax.set_ylabel(labels.get(y, y), fontsize=9)
        ax.set_title(label[s])
    if image is not None:
        figure.colorbar(image, ax=list(axes), label=metric_label(metric), shrink=0.9)
    if any(r["status"] != "ok" for r in rows):
        figure.legend(handles=[h for ax in axes for h in ax.get_lines()
                               if h.get_label() == "failed or diverged"][:1],
                      loc="outside lower right", fontsize=9, frameon=False)
    figure.suptitle(title or metric_label(metric))
    return figure


def _reduced(rows: list[dict], keys: list[str], metric: str) -> dict:
    """(values of ``keys``) -> (worst ``metric`` over the ok rows or nan, any failed)."""
    cells: dict = {}
    for r in rows:
        key = tuple(_as_float(r.get(k)) for k in keys)
        value, failed = cells.get(key, (math.nan, False))
        if r["status"] == "ok":
            v = _as_float(r.get(metric))
            value = v if math.isnan(value) else max(value, v)
        else:
            failed = True
        cells[key] = (value, failed)
    return cells


def _colour_scale(values: list[float]):
    """The heat maps' common colour scale: log where the values span more than 20x."""
    if not values:
        return None
    low, high = min(values), max(values)
    if low > 0 and high / low > 20:
        return colors.LogNorm(low, high)
    return colors.Normalize(low, high if high > low else low + 1e-12)


def _grid_panel(ax, cells: dict, xs: list, ys: list, norm):
    """One heat map of grid cells (axes by index, small grids with their values): (image,
    failed cells)."""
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
    return image, bad


def _scatter_panel(ax, cells: dict, norm):
    """Scattered samples coloured by their value: (image or None, failed samples)."""
    ok = [(k, v) for k, (v, f) in cells.items() if math.isfinite(v)]
    bad = [k for k, (v, f) in cells.items() if f and not math.isfinite(v)]
    image = None
    if ok:
        image = ax.scatter([k[0] for k, _ in ok], [k[1] for k, _ in ok],
                           c=[v for _, v in ok], norm=norm, cmap="viridis", s=40)
    return image, bad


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
    from ..master.interrupts import DeferredInterrupt
    from .spec import figure_metrics
    from .table import read_table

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
        available = {name for row in rows for name in row}
        for metric in metrics or figure_metrics(spec, available):
            interrupt.checkpoint()
            others = [n for n in names if n not in (x, y)]
            figure = sweep_figure(rows, metric, x, y, spec.systems, labels=labels,
                                  title=f"{spec.name}: {metric_label(metric)}" + (
                                      f" (worst over {', '.join(others)})" if others else ""))
            files.append(_save(figure, Path(out_dir) / f"{metric}.{suffix}"))
    return files


def _check_table_metrics(spec, table: Path) -> None:
    """Every metric to draw is a metric column of the table (else SweepSpecError)."""
    from ..system.suggest import unknown
    from .errors import SweepSpecError
    from .spec import figure_metrics
    from .table import ResultsTable, metric_columns

    metrics = metric_columns(ResultsTable(table, [], repair=False).columns)
    problems = [unknown(m, metrics, "metric") for m in figure_metrics(spec, metrics)
                if m not in metrics]
    if problems:
        raise SweepSpecError(f"{table}: " + "; ".join(problems))


def redraw_sweep_figures(spec, table: Path | str, out_dir: Path | str, *, fmu_dir=None,
                         figure_format: str = FIGURE_FORMATS[0],
                         wait_for_lock: bool = False) -> list[Path]:
    """:func:`write_sweep_figures` of a written table (``sweep --figures-only``, ``figures
    SWEEP_DIR``): the metrics checked against its columns first (SweepSpecError), ``out_dir``
    held while they are written (OutputFolderError when another process writes there)."""
    from ..files.lock import hold_folder

    _check_table_metrics(spec, Path(table))
    with hold_folder(out_dir, task=f"figures of sweep {spec.name}", wait=wait_for_lock):
        return write_sweep_figures(spec, table, out_dir, fmu_dir=fmu_dir,
                                   figure_format=figure_format)


def read_sweep_spec(folder: Path | str):
    """The SPEC a sweep folder was written by: its ``spec.toml``, named and with paths relative
    to the SPEC's own folder as ``sweep.json`` says (else the folder's)."""
    import json

    from .spec import parse_spec

    folder = Path(folder)
    try:
        manifest = json.loads((folder / "sweep.json").read_text())
    except (OSError, ValueError):
        manifest = {}
    manifest = manifest if isinstance(manifest, dict) else {}
    base = manifest.get("spec_dir")
    spec = parse_spec(folder / "spec.toml", base_dir=base if isinstance(base, str) else folder)
    if isinstance(manifest.get("name"), str):
        spec.name = manifest["name"]
    return spec
