"""``timoshenko-cosim reproduce``: the paper's Figs. 4-8, the comparison and a report, in one go.

Runs the built-in systems ``free`` (no control, Fig. 4), ``paper`` (the proposed adaptive FTC,
Figs. 5-6) and ``baseline`` (Figs. 7-8) with the paper's settings (10 s) through
:func:`orchestration.api.simulate_system`, each into its own run folder (``OUT/free``,
``OUT/paper``, ``OUT/baseline``: signals.csv, profiles.csv, metrics.json, system.ssp), and
writes into ``OUT``:

* the figures named by the paper's figure (:data:`PAPER_FIGURES`): ``fig4_free_gamma``,
  ``fig4_free_alpha``, ``fig4_free_theta``, ``fig5_paper_gamma``, ``fig5_paper_alpha``,
  ``fig5_paper_theta``, ``fig6_paper_channels``, ``fig7_baseline_*``, ``fig8_baseline_channels``;
  besides them (not in the paper) ``paper_estimates`` (qhat, Qhat), ``<system>_energy`` and
  ``comparison`` (proposed against baseline), each ``.png`` (200 dpi), ``.pdf`` or ``.svg``;
* ``report.md``: the paper's claims (as the docs/results-and-figures.md "What the paper's run shows" states them)
  against this run's numbers, all computed from the recorded signals
  (:func:`orchestration.results.metrics.compute_metrics` and the ratios tau/v, qhat at the end).

``OUT`` follows the rules of a run folder (:func:`orchestration.results.files.run_folder` with
:func:`reproduction_files`): the files of a previous reproduction there give way to the new
ones, a file of those names that the project did not write is replaced only with
``overwrite`` (else the reproduction stops before it runs anything).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..files.atomic import write_atomic
from ..results.files import FIGURE_FORMATS
from ..results.metrics import find_column, parameter_value, theta_desired
from ..system.builtin import CHANNELS

NAME = "reproduce"
HELP = "run free, paper and baseline (10 s) and write the paper's Figs 4-8, the comparison and report.md"
DESCRIPTION = (HELP + ". Figures are named by the paper's figure (fig4_free_gamma.png, ...); "
               "each run's signals, metrics and system are in OUT/free, OUT/paper, OUT/baseline.")
DEFAULT_OUT = Path("results/reproduce")
#: the systems in the order they run
SYSTEMS = ("free", "paper", "baseline")
#: (paper figure, system, run figure keys of orchestration.results.files.FIGURE_NAMES)
PAPER_FIGURES = (("fig4", "free", ("gamma", "alpha", "theta")),
                 ("fig5", "paper", ("gamma", "alpha", "theta")),
                 ("fig6", "paper", ("channels",)),
                 ("fig7", "baseline", ("gamma", "alpha", "theta")),
                 ("fig8", "baseline", ("channels",)))
#: figures of the runs that the paper does not show: (system, figure keys)
EXTRA_FIGURES = (("paper", ("estimates", "energy")), ("free", ("energy",)),
                 ("baseline", ("energy",)))
REPORT_FILE = "report.md"
#: the paper's closed-loop bounds over the last half of the run (docs/results-and-figures.md
#: "What the paper's run shows"): metric -> (bound, unit, what)
CLOSED_LOOP_BOUNDS = {
    "max_abs_error_last_half_rad": (0.01, "rad", "max |theta - theta_d|"),
    "max_abs_gamma_tip_last_half_m": (0.02, "m", "max |gamma(s)| (tip deflection)"),
    "max_abs_alpha_tip_last_half_rad": (0.02, "rad", "max |alpha(s)| (tip rotation)"),
}
#: metrics on which the paper says the proposed law does better than the baseline: -> unit, what
COMPARED = {
    "max_abs_error_last_half_rad": ("rad", "max |theta - theta_d|, last half"),
    "max_abs_gamma_tip_last_half_m": ("m", "max |gamma(s)|, last half"),
    "max_abs_alpha_tip_last_half_rad": ("rad", "max |alpha(s)|, last half"),
    "rms_error_rad": ("rad", "RMS of theta - theta_d over the run"),
    "peak_abs_tip_force_actuator_output": ("N", "peak |tau_1| (tip force)"),
    "peak_abs_tip_moment_actuator_output": ("N m", "peak |tau_2| (tip moment)"),
    "peak_abs_hub_torque_actuator_output": ("N m", "peak |tau_3| (hub torque)"),
}


@dataclass
class Reproduction:
    """What :func:`reproduce` ran and wrote."""

    out_dir: Path
    reports: dict                      # system -> orchestration.api.RunReport
    figures: list[Path] = field(default_factory=list)
    report: Path | None = None


def figure_file_names(figure_format: str = FIGURE_FORMATS[0]) -> list[str]:
    """The figure files :func:`reproduce` writes (all of them for the built-in systems)."""
    names = [f"{figure}_{system}_{key}" for figure, system, keys in PAPER_FIGURES for key in keys]
    names += [f"{system}_{key}" for system, keys in EXTRA_FIGURES for key in keys]
    return [f"{name}.{figure_format}" for name in [*names, "comparison"]]


def reproduction_files() -> tuple[str, ...]:
    """Every file :func:`reproduce` may write into its folder (the figures in any format)."""
    return (REPORT_FILE, *(name for suffix in FIGURE_FORMATS for name in figure_file_names(suffix)))


def reproduce(out_dir: Path | str = DEFAULT_OUT, *, fmu_dir=None, stop_time: float = 10.0,
              figure_format: str = FIGURE_FORMATS[0], progress: bool = False,
              overwrite: bool = False, wait_for_lock: bool = False) -> Reproduction:
    """Run free, paper and baseline for ``stop_time`` seconds [s] (the paper: 10) and write the
    paper's figures, the comparison and ``report.md`` into ``out_dir`` (see the module doc).
    ``overwrite``, ``wait_for_lock``: as for :func:`orchestration.api.simulate_system`, for
    ``out_dir`` (report.md and the figures) and the run folders in it."""
    from ..api import DEFAULT_FMU_DIR, simulate_system
    from ..figures import comparison_figure, result_run_figures, save_figure
    from ..results.files import run_folder
    from ..master.interrupts import DeferredInterrupt

    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"figure format {figure_format!r}: expected one of "
                         f"{', '.join(FIGURE_FORMATS)}")
    out = Path(out_dir)
    with run_folder(out, overwrite=overwrite, wait=wait_for_lock, names=reproduction_files(),
                    task="reproduction of the paper's figures"):
        reports = {}
        for system in SYSTEMS:
            if progress:
                print(f"{system}: {stop_time:g} s", file=sys.stderr)
            reports[system] = simulate_system(
                system, fmu_dir=fmu_dir or DEFAULT_FMU_DIR, stop_time=stop_time,
                out_dir=out / system, figures=False, progress=progress, overwrite=overwrite,
                wait_for_lock=wait_for_lock)
        result = Reproduction(out, reports)
        with DeferredInterrupt():  # Ctrl-C: KeyboardInterrupt after the figures
            makers = {s: result_run_figures(r.result) for s, r in reports.items()}
            wanted = [(f"{figure}_{system}_{key}", system, key)
                      for figure, system, keys in PAPER_FIGURES for key in keys]
            wanted += [(f"{system}_{key}", system, key)
                       for system, keys in EXTRA_FIGURES for key in keys]
            for name, system, key in wanted:
                if key in makers[system]:
                    result.figures.append(save_figure(
                        makers[system][key](), out / f"{name}.{figure_format}", key))
            runs = {"proposed": reports["paper"].result.signals,
                    "baseline": reports["baseline"].result.signals}
            result.figures.append(comparison_figure(
                runs, out / f"comparison.{figure_format}",
                theta_d=theta_desired(reports["paper"].result.parameters)))
        result.report = write_report(result, out / REPORT_FILE)
    return result


# ----------------------------------------------------------------------------------- report

def _number(value: float, unit: str = "") -> str:
    text = "-" if value is None or not math.isfinite(value) else f"{value:.3g}"
    return f"{text} {unit}".rstrip()


def effectiveness_ratios(signals, parameters) -> list[float]:
    """Per channel the median of tau_i / v_i after its failure time (rows where |v_i| > 1e-9):
    the effectiveness the actuator delivered [1]; nan without those columns."""
    time = np.asarray(signals["time"], dtype=float)
    ratios = []
    for channel in CHANNELS:
        ideal = find_column(signals, f"{channel}_ideal")
        actuator = ideal.split(".", 1)[0] if ideal else None
        output = find_column(signals, channel, component=actuator)
        failure = float(parameter_value(parameters, f"{channel}_failure_time", 0.0))
        if ideal is None or output is None:
            ratios.append(math.nan)
            continue
        v = np.asarray(signals[ideal], dtype=float)
        keep = (time >= failure) & (np.abs(v) > 1e-9)
        tau = np.asarray(signals[output], dtype=float)
        ratios.append(float(np.median(tau[keep] / v[keep])) if keep.any() else math.nan)
    return ratios


def final_estimates(signals) -> list[float]:
    """qhat_i at the end of the run [1] (nan where not recorded)."""
    values = []
    for i in (1, 2, 3):
        column = find_column(signals, f"qhat[{i}]")
        values.append(float(signals[column][-1]) if column is not None else math.nan)
    return values


def report_rows(reproduction: Reproduction) -> list[tuple[str, str, str, str]]:
    """(paper figure, quantity, the paper's claim, this run) of :data:`REPORT_FILE`, every
    number of the last column computed from the runs."""
    reports = reproduction.reports
    free, paper, baseline = (reports[s].metrics for s in SYSTEMS)
    signals = reports["paper"].result.signals
    time = signals["time"]
    half = f"t >= {time[0] + 0.5 * (time[-1] - time[0]):g} s"
    rows = [
        ("4", f"free arm: max |gamma(s)|, {half}", "no control: the arm keeps vibrating",
         _number(free.get("max_abs_gamma_tip_last_half_m"), "m")),
        ("4", f"free arm: max |theta - pi/3|, {half}", "no control: the hub is not held",
         _number(free.get("max_abs_error_last_half_rad"), "rad")),
    ]
    for metric, (bound, unit, what) in CLOSED_LOOP_BOUNDS.items():
        value = paper.get(metric, math.nan)
        verdict = "holds" if value < bound else "does not hold"
        rows.append(("5", f"proposed: {what}, {half}", f"< {bound:g} {unit}",
                     f"{_number(value, unit)} ({verdict})"))
    parameters = reports["paper"].result.parameters
    delivered = effectiveness_ratios(signals, parameters)
    set_to = [float(parameter_value(parameters, f"{c}_effectiveness", math.nan)) for c in CHANNELS]
    rows.append(("6", "proposed: tau_i / v_i after the failure (median)",
                 "the actuators lose effectiveness: " + ", ".join(f"{v:g}" for v in set_to),
                 ", ".join(_number(r) for r in delivered)))
    estimates = final_estimates(signals)
    rows.append(("-", f"proposed: qhat_i at t = {time[-1]:g} s (estimates of 1/varsigma_i = "
                      + ", ".join(f"{1 / v:.3g}" for v in set_to) + ")",
                 "law (34) compensates the loss of effectiveness",
                 ", ".join(_number(e) for e in estimates)))
    for metric, (unit, what) in COMPARED.items():
        a, b = paper.get(metric, math.nan), baseline.get(metric, math.nan)
        better = ("proposed smaller" if a < b else "baseline smaller" if b < a else "equal")
        ratio = f", ratio {max(a, b) / min(a, b):.3g}" if min(a, b) > 0 else ""
        rows.append(("5 vs 7-8", f"{what}: proposed vs baseline", "proposed does better",
                     f"{_number(a, unit)} vs {_number(b, unit)}: {better}{ratio}"))
    return rows


def write_report(reproduction: Reproduction, path: Path) -> Path:
    """``report.md``: the claims table and the list of figures."""
    rows = report_rows(reproduction)
    stop = {s: float(r.result.signals["time"][-1]) for s, r in reproduction.reports.items()}
    lines = ["# The paper's claims against this run", "",
             "Zhao, Liu, He, Hong, Li, Automatica 2021, Section 4, as "
             "docs/results-and-figures.md's \"What the paper's run shows\" states it; this run: "
             + ", ".join(f"`{s}` {t:g} s" for s, t in stop.items())
             + " (`timoshenko-cosim reproduce`). Every number in the last column is computed "
               "from the recorded signals (each run's `signals.csv`, `metrics.json`).", "",
             "| Fig. | quantity | the paper's claim | this run |", "|---|---|---|---|"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    lines += ["", "## Figures", ""]
    lines += [f"- `{p.name}`" for p in reproduction.figures]
    lines += ["", "Each run's files: " + ", ".join(f"`{s}/`" for s in reproduction.reports), ""]
    return write_atomic(path, "\n".join(lines))


# ----------------------------------------------------------------------------------- command line

def add_arguments(parser) -> None:
    from .options import add_figure_format_option, add_fmu_dir_option, add_quiet_option, add_wait_option

    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"output folder (default {DEFAULT_OUT})")
    add_fmu_dir_option(parser)
    add_quiet_option(parser)
    parser.add_argument("--overwrite", action="store_true",
                        help="replace files of the names reproduce writes (report.md, the "
                             "figures; the run files in the run folders) that no run of this "
                             "project wrote (by default it refuses them)")
    parser.add_argument("--stop-time", type=float, default=10.0, help=argparse.SUPPRESS)  # tests: short runs
    add_figure_format_option(parser)
    add_wait_option(parser)


def run(args) -> int:
    """The ``reproduce`` subcommand."""
    from .run_lengths import refused_lengths

    refused = refused_lengths(args)  # its hidden --stop-time, as every command's times
    if refused is not None:
        return refused
    from ..master.simulation import SimulationError
    from ..files.lock import OutputFolderError
    from ..system.description import SystemDescriptionError

    try:
        done = reproduce(args.out, fmu_dir=args.fmu_dir, stop_time=args.stop_time,
                         figure_format=args.figure_format, progress=not args.quiet,
                         overwrite=args.overwrite, wait_for_lock=args.wait_for_lock)
    except (OutputFolderError, SystemDescriptionError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except SimulationError as error:
        print(f"\nFAILED: {error}", file=sys.stderr)
        return 1
    except OSError as error:
        print(f"\nFAILED: writing into {args.out} failed: {error}", file=sys.stderr)
        return 1
    if not args.quiet:  # --quiet: the folder alone (the report is report.md)
        print(done.report.read_text())
    print(f"figures, report.md and the runs in {done.out_dir}/")
    return 0


__all__ = ["PAPER_FIGURES", "EXTRA_FIGURES", "REPORT_FILE", "Reproduction", "reproduce",
           "reproduction_files",
           "figure_file_names", "report_rows", "write_report", "add_arguments", "run"]
