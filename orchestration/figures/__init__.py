"""Figures of a run, in the style of the paper's Figs. 4-8 (Section 4), and run comparisons.

Every function takes plain structured arrays, as recorded by the master
(:class:`~orchestration.master.simulation.SimulationResult`) or read back from ``signals.csv`` /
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
in one of :data:`~orchestration.results.files.FIGURE_FORMATS` (PNG at :data:`DPI` dots per inch,
PDF, SVG: ``--figure-format``). Log axes span whole decades with one label per decade
(:func:`decade_log_axis`); legends sit beside or above the axes, off the curves.

The package: :mod:`~.common` (columns, new figures, saving, log axes), :mod:`~.surfaces` and
:mod:`~.signals` (one run's figures), :mod:`~.runs` (which figures a run makes, written into a
folder), :mod:`~.recorded` (a run read back from its folder), :mod:`~.comparison` and
:mod:`orchestration.cli.figures` (``timoshenko-cosim figures FOLDER... [--compare]``, also
``python -m orchestration.figures``). A sweep's figures are :mod:`orchestration.sweep.figures`
(this package serves their names too: ``sweep_figure``, ``write_sweep_figures``, ...).
"""

import importlib

#: public name -> the module that defines it (imported on first use: matplotlib is loaded only
#: when a figure is drawn, not by the command line's parser, which takes .command)
_SOURCES = {
    "find_column": "..results.metrics", "FIGURE_FORMATS": "..results.files",
    "add_figure_format_option": "..cli.options", "main": "..cli.figures",
    **dict.fromkeys(("CHANNELS", "DPI", "decade_log_axis", "has_channels", "late_start"),
                    ".common"),
    **dict.fromkeys(("build_comparison_figure", "comparison_figure", "moving_rms"),
                    ".comparison"),
    **dict.fromkeys(("NotARunFolder", "RecordedRun", "load_run", "read_run"), ".recorded"),
    **dict.fromkeys(("result_figures", "result_run_figures", "run_figures", "save_figure",
                     "write_run_figures"), ".runs"),
    **dict.fromkeys(("angle_figure", "channels_figure", "energy_figure", "estimates_figure",
                     "has_estimates"), ".signals"),
    "surface_figure": ".surfaces",
    # a sweep's figures (orchestration.sweep.figures), served here by their old names too
    **dict.fromkeys(("metric_label", "read_sweep_spec", "redraw_sweep_figures", "sweep_figure",
                     "sweep_labels", "write_sweep_figures"), "..sweep.figures"),
}


def __getattr__(name: str):
    if name not in _SOURCES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_SOURCES[name], __name__), name)
    globals()[name] = value  # once: later lookups (and monkeypatching) see the module's own
    return value


def __dir__():
    return sorted([*globals(), *_SOURCES])


__all__ = [
    "CHANNELS", "DPI", "FIGURE_FORMATS", "find_column", "has_channels", "surface_figure",
    "angle_figure", "channels_figure", "estimates_figure", "energy_figure", "has_estimates",
    "run_figures", "result_run_figures", "save_figure", "write_run_figures", "metric_label",
    "comparison_figure", "build_comparison_figure", "result_figures", "load_run", "moving_rms",
    "decade_log_axis", "late_start", "sweep_figure", "write_sweep_figures", "sweep_labels",
    "add_figure_format_option", "main", "read_run", "RecordedRun", "NotARunFolder",
    "redraw_sweep_figures", "read_sweep_spec",
]
