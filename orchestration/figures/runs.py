"""The figures of one run: those its data can make, written into a folder; from a
:class:`~orchestration.master.simulation.SimulationResult` or a run read back from its folder
(:class:`~orchestration.figures.recorded.RecordedRun`)."""

from __future__ import annotations

import functools
from pathlib import Path

from matplotlib.figure import Figure

from ..results.files import FIGURE_FORMATS, FIGURE_NAMES, GENERIC_FIGURE
from ..results.metrics import find_column, parameter_value
from ..system.defaults import THETA_D
from .common import _check_format, _save, has_channels
from .signals import angle_figure, channels_figure, energy_figure, estimates_figure, has_estimates
from .surfaces import surface_figure


def run_figures(signals, profiles, theta_d: float = THETA_D, title_prefix: str = "", *,
                length: float = 1.0, profile_indices: dict | None = None,
                max_rows: int = 200, units: dict | None = None,
                arm: bool | None = None) -> dict:
    """The figures the data of one run can make: key (of
    :data:`~orchestration.results.files.FIGURE_NAMES`) -> a function that builds that Figure.

    A run of a system without the arm (``arm`` False: ``orchestration.system.arm``; None, not known:
    when its columns make none of the arm's figures) makes the generic figure only: outputs
    (every recorded output over time, one panel per component, ``units``: column -> (unit,
    ...) on the axes). A run of the arm makes:

    gamma, alpha (when ``profiles`` has them), theta (when the signals have ``theta``),
    channels (actuator outputs), estimates (qhat/Qhat of the adaptive law), energy (the arm's
    ``energy``). ``profile_indices``: column -> element indices j
    (``SimulationResult.profile_positions``); ``length``: arm length s [m].
    """
    makers = {} if arm is False else _arm_figures(signals, profiles, theta_d, title_prefix,
                                                  length, profile_indices, max_rows)
    generic = arm is False or (arm is None and not makers)
    if generic and signals is not None and len(signals) and len(_columns(signals)) > 1:
        from .outputs import outputs_figure

        makers[GENERIC_FIGURE] = functools.partial(outputs_figure, signals, units,
                                              title_prefix=title_prefix)
    return makers


def _arm_figures(signals, profiles, theta_d, title_prefix, length, profile_indices,
                 max_rows) -> dict:
    """The arm's figures ``run_figures`` makes of the data."""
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


def _columns(signals) -> tuple[str, ...]:
    return signals.dtype.names or ()


def in_documented_units(signals, units: dict):
    """``signals`` with each column of ``units`` (``SimulationResult.units``: column -> (unit,
    factor, offset, problem)) in the unit the figures label it with: converted (a copy), or
    left out with a RuntimeWarning where its block's unit cannot be converted (never drawn
    under another unit's label)."""
    convert = {c: u for c, u in units.items() if signals is not None
               and c in (signals.dtype.names or ()) and (u[3] is not None or u[1:3] != (1.0, 0.0))}
    if not convert:
        return signals
    import warnings

    import numpy as np

    dropped = [c for c, u in convert.items() if u[3] is not None]
    if dropped:
        warnings.warn(f"left out of the figures (unit cannot be converted): {'; '.join(units[c][3] for c in dropped)}",
                      RuntimeWarning, stacklevel=3)
    kept = [n for n in signals.dtype.names if n not in dropped]
    converted = np.empty(len(signals), dtype=[(n, signals.dtype[n]) for n in kept])
    for name in kept:
        unit = convert.get(name)
        converted[name] = signals[name] if unit is None else unit[1] * signals[name] + unit[2]
    return converted


def save_figure(figure: Figure, path, key: str | None = None) -> Path:
    """Write ``figure`` to ``path`` (format by its suffix: png, pdf, svg) and free it; ``key``
    of a run figure (the surfaces are cropped to their content)."""
    return _save(figure, Path(path), tight=key in ("gamma", "alpha"))


def write_run_figures(signals, profiles, out_dir, theta_d: float = THETA_D,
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
    units = getattr(result, "units", None) or {}
    return run_figures(
        in_documented_units(result.signals, units),
        result.profiles,
        theta_d=float(parameter_value(parameters, "theta_d", THETA_D)),
        title_prefix=result.system if title_prefix is None else title_prefix,
        length=float(parameter_value(parameters, "arm_length", 1.0)),
        profile_indices=result.profile_positions, units=units,
        arm=getattr(result, "arm", None))


def result_figures(result, out_dir, title_prefix: str | None = None,
                   parameters: dict | None = None, *,
                   figure_format: str = FIGURE_FORMATS[0]) -> list[Path]:
    """Write the figures of a :class:`SimulationResult` (:func:`result_run_figures`) into
    ``out_dir`` in ``figure_format``, as :func:`write_run_figures` does."""
    suffix = _check_format(figure_format)
    return [save_figure(make(), Path(out_dir) / f"{FIGURE_NAMES[key]}.{suffix}", key)
            for key, make in result_run_figures(result, title_prefix, parameters).items()]
