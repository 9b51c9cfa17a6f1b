"""The options of one run, written once: :class:`RunOptions` (what the master does) and
:class:`OutputOptions` (what is written of it, and where).

Each field carries, next to it, its default (from ``orchestration.system.defaults``), its
check (a ValueError naming the option, its value and what is allowed), a one-line doc with
its unit and, where the command line offers it, its flag and help text
(``orchestration.cli.run_options`` makes the arguments from them). The API
(``simulate_system``, ``prepare_system(...).simulate``, ``compare_systems``), the master
(``simulate``), the run label and the sweep SPEC take these objects; their flat keywords
build them (:func:`split_options`).

What the system is - ``system``, ``fmu_dir``, ``set``/``replace``/``map``,
``allow_external_fmus``, ``ssp_size_limit`` - stays arguments of the calls: they are read
before a run (``prepare_system`` reads them once for many runs) and ``compare_systems`` has
one of each per side, which one object would not say.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from . import algorithms as algorithm
from ..results.files import FIGURE_FORMATS
from ..system.block_sets import check_block_set
from ..system.defaults import (ALGORITHM, BLOCK_SET, BLOCK_SETS, CORRECTIONS, EXTRAPOLATION,
                               EXTRAPOLATIONS, HALVINGS, MAX_CORRECTIONS, MAX_HALVINGS,
                               OUTPUT_INTERVAL, PROFILE_INTERVAL, STEP, STEPPING, STEPPINGS,
                               STOP_TIME)

#: bytes of recorded rows a result keeps in memory by default, per table (``keep_in_memory``):
#: 4 MiB, every row of 10 s of the paper's 34 signals at every 1 ms step (2.8 MB), so a run
#: of any length needs ~10 MB for its rows
KEEP_IN_MEMORY = 4 * 2 ** 20


def _time(name: str, value, *, none: bool = True) -> None:
    """A time [s]: None (where ``none``) or a finite number > 0."""
    if value is None and none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r} s is out of range: must be a finite number > 0"
                         + (" or None" if none else ""))


def _stop_time(name: str, value) -> None:
    # any finite number: the master checks it against the system's start time
    if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                              or not math.isfinite(value)):
        raise ValueError(f"{name} = {value!r} s is out of range: must be a finite number or None")


def _choice(choices):
    def check(name: str, value) -> None:
        allowed = choices() if callable(choices) else choices
        if value not in allowed:
            raise ValueError(f"{name} = {value!r}; allowed: {', '.join(allowed)}")
    return check


def _extrapolation(name: str, value) -> None:
    # an int, not a bool or 1.0: the SPEC and the API must say which one they mean
    if isinstance(value, bool) or not isinstance(value, int) or value not in EXTRAPOLATIONS:
        raise ValueError(f"{name} = {value!r}; allowed: "
                         f"{', '.join(str(e) for e in EXTRAPOLATIONS)} (0: hold each exchanged "
                         "value over the step, 1: extrapolate each Real input linearly, 2: by "
                         "the parabola through its last three values)")


def _whole_number(maximum: int, meaning: str):
    """The check of an int option in 0..``maximum`` (not a bool, not a float); ``meaning``
    says what its values do, in the message."""
    def check(name: str, value) -> None:
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= maximum:
            raise ValueError(f"{name} = {value!r}; allowed: a whole number 0..{maximum} "
                             f"({meaning})")
    return check


_corrections = _whole_number(MAX_CORRECTIONS, "0: each block steps once per communication step; "
                             "K: K corrector passes, the blocks rolled back and stepped again")
_halvings = _whole_number(MAX_HALVINGS, "the finest sub-step is H / 2^max_halvings")


def _tolerance(name: str, value) -> None:
    from .error_control import Tolerance

    Tolerance.from_setting(value)  # its ValueError names the entry and what is allowed


def _block_set(name: str, value) -> None:
    check_block_set(value)  # its ValueError names the block sets


def _figure_format(name: str, value) -> None:
    if value not in FIGURE_FORMATS:
        raise ValueError(f"{name} {value!r}: expected one of {', '.join(FIGURE_FORMATS)}")


def _flag(name: str, value) -> None:
    if not isinstance(value, bool):
        raise ValueError(f"{name} = {value!r}: must be True or False")


def _patterns(name: str, value) -> None:
    if value is not None and (isinstance(value, (str, bytes))
                              or not all(isinstance(p, str) for p in value)):
        raise ValueError(f"{name} = {value!r}: must be None or a list of fnmatch patterns "
                         "of \"component.variable\" (strings)")


def _envelope(name: str, value) -> None:
    from .envelope import Envelope

    Envelope.from_setting(value)  # its ValueError names the entry and what is allowed


def _byte_count(name: str, value) -> None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        raise ValueError(f"{name} = {value!r}: must be None (every row) or a whole number of "
                         "bytes >= 0")


def _folder(name: str, value) -> None:
    if value is not None and not isinstance(value, (str, Path)):
        raise ValueError(f"{name} = {value!r}: must be None or a folder path")


def option(default, doc: str, check, cli: dict | None = None, sweep: bool = False, **kwargs):
    """A field of an options class: ``default``, its one-line ``doc`` (with its unit),
    ``check(name, value)`` raising ValueError, and ``cli``: the command line's argument
    (``flag``, ``help`` (a template: ``{default}``), ``aliases``, ``type``, ``choices``,
    ``action``, ``metavar``, ``given``: the argparse default that means "not given", the
    field's default then; ``invert``: a store_true flag that sets the field False);
    ``sweep``: a key of the sweep SPEC (``orchestration.sweep.spec``)."""
    metadata = {"doc": doc, "check": check, "cli": cli, "sweep": sweep}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=metadata, **kwargs)
    return field(default=default, metadata=metadata, **kwargs)


def field_default(f: dataclasses.Field):
    """The default of the options field ``f`` (a fresh copy of a list's or dict's)."""
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _algorithm_help() -> str:
    return "the master algorithm (docs/numerics.md 'Master algorithms'): " + "; ".join(
        f"{name}: {cls.description}" + (" (default)" if name == ALGORITHM else "")
        for name, cls in algorithm.ALGORITHMS.items())


class _Checked:
    """Every field checked at construction (``option``'s ``check``)."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            f.metadata["check"](f.name, getattr(self, f.name))
        if getattr(self, "record", None) is not None:  # a list given: held as a tuple
            object.__setattr__(self, "record", tuple(self.record))
        if getattr(self, "tolerance", None) is not None:  # held as the command line writes it
            from .error_control import Tolerance

            object.__setattr__(self, "tolerance",
                               tuple(Tolerance.from_setting(self.tolerance).texts()))


@dataclass(frozen=True)
class RunOptions(_Checked):
    """The options of one run (the module docstring); the field's doc says each."""

    stop_time: float | None = option(
        None, "end time [s] (None: the system's, 10 s for the built-in ones)", _stop_time,
        {"flag": "--stop-time", "type": float, "given": None,
         "help": f"end time [s] (default: the system file's default experiment, else "
                 f"{STOP_TIME:g} s after its start)"}, sweep=True)
    step: float | None = option(
        None, "communication step H [s] (None: the system's default experiment's, else 1 ms)",
        _time,
        {"flag": "--step", "type": float, "given": None,
         "help": f"communication step [s] (default: the system file's default experiment, else "
                 f"{STEP:g}, see docs/numerics.md)"}, sweep=True)
    output_interval: float | None = option(
        OUTPUT_INTERVAL, "signal recording interval [s], a multiple of the step (None: every "
        "step; the default is every step for a system file whose step does not divide it)",
        _time,
        {"flag": "--output-interval", "type": float, "given": None,
         "help": "signal recording interval [s] (default {default:g}; for a system file whose "
                 "step does not divide it, every step)"}, sweep=True)
    profile_interval: float | None = option(
        PROFILE_INTERVAL, "profile recording interval [s] (gamma, alpha along the arm; None: "
        "about every 0.05 s)", _time,
        {"flag": "--profile-interval", "type": float, "given": None,
         "help": "interval of the gamma/alpha profile recording [s] (default {default:g}; only "
                 "systems with the arm have profiles)"})
    algorithm: str = option(
        ALGORITHM, "the master algorithm, a name in orchestration.master.algorithms.ALGORITHMS",
        _choice(algorithm.names),
        {"flag": "--algorithm", "aliases": ("--ordering",), "choices": algorithm.names,
         "help": _algorithm_help}, sweep=True)
    stepping: str = option(
        STEPPING, "the executor of the steps: auto (compiled where it builds), compiled or "
        "python (orchestration.master.stepping; bit-identical results)", _choice(STEPPINGS),
        {"flag": "--stepping", "choices": STEPPINGS,
         "help": "the master's step loop: compiled C (built with gcc on first use), Python, or "
                 "auto (compiled where it builds); same results"})
    extrapolation: int = option(
        EXTRAPOLATION, "what the master sets an input to over a step [t_k, t_k + H]: 0 the "
        "value exchanged at t_k (hold), 1 each Real value extrapolated linearly from t_(k-1) "
        "and t_k to the step's midpoint (second order), 2 the mean over the step of the "
        "parabola through t_(k-2), t_(k-1), t_k (not with the sequential algorithm, nor FMI "
        "3.0 blocks; docs/numerics.md 'Input extrapolation')", _extrapolation,
        {"flag": "--extrapolation", "type": int, "choices": EXTRAPOLATIONS,
         "help": "the inputs over a step: 0 (default) the values exchanged at its start, held; "
                 "1 each Real value extrapolated linearly to the step's midpoint from the last "
                 "two communication points (second order in H where the inputs are smooth, "
                 "a smaller stable step); 2 the mean over the step of the parabola through the "
                 "last three (docs/numerics.md 'Input extrapolation')"}, sweep=True)
    corrections: int = option(
        CORRECTIONS, "corrector passes per communication step: after the step from t_k every "
        "block is rolled back to t_k (fmi2SetFMUstate) and stepped again on each Real input's "
        "mean over the step, its values at t_k and t_k+1; 0: step once (not with the "
        "sequential algorithm, nor FMI 3.0 blocks; docs/numerics.md 'Iterative coupling')",
        _corrections,
        {"flag": "--corrections", "type": int, "metavar": "K",
         "help": "corrector passes per step (default {default}): roll every block back and step "
                 "again on each Real input's mean over the step, K times; second order in H, "
                 "~(K+1)x the doSteps (docs/numerics.md 'Iterative coupling')"}, sweep=True)
    rollback_fallback: bool = option(
        False, "with corrections and a block that cannot get and set its state "
        "(canGetAndSetFMUstate false): run without the corrections (the prediction only) and "
        "say so in the run's notes, instead of refusing the run", _flag,
        {"flag": "--rollback-fallback",
         "help": "with --corrections and a block that cannot roll back (canGetAndSetFMUstate "
                 "false): run the prediction only and note it, instead of refusing"},
        sweep=True)
    tolerance: object = option(
        None, "error control (held as its entries' texts, ('1e-06', 'plant.theta=1e-07')): "
        "None (fixed steps), X (every exchanged Real output within "
        "|y - y_pred| <= X (1 + |y|)), {'plant.theta': 1e-6} or ['plant.theta=1e-6'] (those "
        "outputs within the limit, in their unit): each communication step crossed in "
        "sub-steps H / 2^m, a sub-step whose corrected values differ from the predicted by "
        "more rejected and halved (needs corrections >= 1 and extrapolation 0; "
        "orchestration.master.error_control, docs/numerics.md 'Error control')", _tolerance,
        {"flag": "--tolerance", "action": "append", "given": [], "metavar": "[NAME=]X",
         "help": "error control, with --corrections K >= 1: sub-steps H/2^m within each step, "
                 "halved while a controlled output's corrected and predicted values differ "
                 "by more than X (NAME=X: that output, fnmatch pattern, in its unit; X alone: "
                 "every exchanged output, relative above 1); repeatable; the recording stays "
                 "on the step grid (docs/numerics.md 'Error control')"}, sweep=True)
    max_halvings: int = option(
        HALVINGS, "with a tolerance: the finest sub-step H / 2^max_halvings, taken whatever "
        "its error ratio (counted as forced)", _halvings,
        {"flag": "--max-halvings", "type": int, "metavar": "M",
         "help": "with --tolerance: the finest sub-step is H / 2^M (default {default})"},
        sweep=True)
    blocks: str = option(
        BLOCK_SET, "the block set: python (the FMUs the system names) or native (each "
        "pythonfmu component on its C twin <fmu_dir>/<identifier>C.fmu, before replace; "
        "orchestration.system.block_sets)", _block_set,
        {"flag": "--blocks", "choices": BLOCK_SETS,
         "help": "python (default): the FMUs the system names; native: each pythonfmu block on "
                 "its C twin in --fmu-dir (timoshenko-cosim build --native), before any "
                 "--replace (docs/native-and-fmi3.md 'Native edition')"}, sweep=True)
    envelope: object = option(
        None, "when the run counts as diverged: None (the default bounds), 'off', "
        "{'plant.theta': 0.5} or ['plant.theta=0.5'] (orchestration.master.envelope)",
        _envelope,
        {"flag": "--envelope", "action": "append", "given": [], "metavar": "NAME=LIMIT",
         "help": "when a run counts as diverged: COMPONENT.VARIABLE (fnmatch pattern) within "
                 "|value - centre| <= LIMIT instead of its default bound (inf or off: none), "
                 "repeatable; --envelope off: no check (docs/troubleshooting.md 'When a run diverges')"}, sweep=True)
    error_estimate: bool = option(
        False, "estimate the coupling error: after a run that finished, a companion run of "
        "the same system and options at H/2 (twice the steps), and per recorded "
        "Real signal F * max |y_H - y_H/2| (F = 2: first order; docs/numerics.md 'The run's own "
        "error estimate'): "
        "RunReport.error_estimate, metrics.json's coupling_error_estimate", _flag,
        {"flag": "--error-estimate",
         "help": "estimate the run's coupling error from a companion run at half the step "
                 "(same system and options; twice the steps: the paper's run takes 2.6x as long "
                 "with it as without): 2 x the largest "
                 "difference of each signal, measured 1.0-1.6x the true error in the paper's "
                 "run; printed for theta and the tip deflection, per signal in metrics.json "
                 "(docs/numerics.md 'The run's own error estimate': how far to trust it, "
                 "where it fails)"},
        sweep=True)
    record: tuple[str, ...] | None = option(
        None, "fnmatch patterns of the outputs to record (None: all)", _patterns)
    time_calls: bool = option(
        False, "time every FMI call of the steps: result.call_times [s]", _flag)
    progress: bool = option(False, "show a progress bar (runs longer than a second)", _flag)
    keep_in_memory: int | None = option(
        KEEP_IN_MEMORY, "bytes of recorded rows the result holds at most per table (None: "
        "every row; past it every 2nd, 4th, ... row; the files and metrics have every row)",
        _byte_count)

    def __post_init__(self):
        super().__post_init__()
        # what the loop of another shape (the sequential one) cannot do: (option, the
        # algorithm's capability, why)
        for name, capability, why in (
                ("extrapolation", "extrapolates", "that schedule holds its values "
                 "(extrapolation runs in the exchange-then-step loop only)"),
                ("corrections", "corrects", "that schedule's loop steps each block once "
                 "(corrections run in the exchange-then-step loop only)")):
            value = getattr(self, name)
            if value and getattr(algorithm.ALGORITHMS[self.algorithm], capability) is False:
                able = [n for n, c in algorithm.ALGORITHMS.items() if getattr(c, capability)]
                raise ValueError(f"{name} = {value!r} with algorithm = {self.algorithm!r}: "
                                 f"{why}; allowed with {name} = {value!r}: {', '.join(able)}")

        if self.tolerance is not None and (not self.corrections or self.extrapolation):
            raise ValueError(
                f"tolerance = {', '.join(self.tolerance)} with corrections = "
                f"{self.corrections!r} and extrapolation = {self.extrapolation!r}: error "
                f"control judges each sub-step by its corrector passes against a held "
                f"prediction; allowed: corrections >= 1 with extrapolation = 0 (e.g. "
                f"--corrections 1 --tolerance {' --tolerance '.join(self.tolerance)})")

    def replaced(self, **changes) -> "RunOptions":
        """A copy with ``changes`` (checked as at construction)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class OutputOptions(_Checked):
    """What a run writes, and where (the fields' docs say each)."""

    out_dir: Path | str | None = option(
        None, "folder for signals.csv, profiles.csv, metrics.json, figures and system.ssp (the "
        "system that ran, runnable wherever the folder is copied; None: nothing written)",
        _folder)
    figures: bool = option(
        True, "write the figures into out_dir", _flag,
        {"flag": "--no-figures", "invert": True, "help": "skip the figures"})
    figure_format: str = option(
        FIGURE_FORMATS[0], "the figures' file format: png (200 dpi), pdf or svg",
        _figure_format)
    overwrite: bool = option(
        False, "replace files of a run's names in out_dir that this project did not write "
        "(else OutputFolderError, orchestration.results.files)", _flag,
        {"flag": "--overwrite",
         "help": "replace files of a run's names in the output folder that no run of this "
                 "project wrote (by default the run refuses them)"})
    wait_for_lock: bool = option(
        False, "wait while another process writes into out_dir (else OutputFolderBusy)", _flag)


#: the flat keyword that names a field by its former name: keyword -> field
ALIASES = {"ordering": "algorithm"}


def split_options(function: str, keywords: dict, options: RunOptions | None = None,
                  output: OutputOptions | None = None, *, base: RunOptions | None = None,
                  takes_output: bool = True) -> tuple[RunOptions, OutputOptions | None, dict]:
    """(RunOptions, OutputOptions, the other keywords) of a call of ``function`` with flat
    ``keywords``: each run option over ``options`` (else over ``base``, else the defaults),
    each output option over ``output``. TypeError for a keyword given with ``options=`` /
    ``output=`` too, or under both of its names (``ordering`` and ``algorithm``)."""
    keywords = dict(keywords)
    for old, new in ALIASES.items():
        if old in keywords:
            if new in keywords:
                raise TypeError(f"{function}() got both {old}= and {new}= (the same option: "
                                f"give {new}=)")
            keywords[new] = keywords.pop(old)
    run_names = {f.name for f in dataclasses.fields(RunOptions)}
    output_names = {f.name for f in dataclasses.fields(OutputOptions)} if takes_output else set()
    run = {k: keywords.pop(k) for k in list(keywords) if k in run_names}
    out = {k: keywords.pop(k) for k in list(keywords) if k in output_names}
    for given, values, what in ((options, run, "options"), (output, out, "output")):
        if given is not None and values:
            raise TypeError(f"{function}() got {', '.join(f'{k}=' for k in sorted(values))} "
                            f"and {what}= (give each option once: in {what}= or as a keyword)")
    run_options = options if options is not None else (base or RunOptions()).replaced(**run)
    output_options = None
    if takes_output:
        output_options = output if output is not None else OutputOptions(**out)
    return run_options, output_options, keywords


def describe(*classes) -> str:
    """The fields of ``classes`` for a docstring: name, doc and default, one entry each."""
    import textwrap

    lines = []
    for cls in classes:
        lines.append(f"\n    {cls.__name__}:")
        for f in dataclasses.fields(cls):
            text = f"{f.metadata['doc']} (default {field_default(f)!r})"
            lines += textwrap.wrap(text, 96, initial_indent=f"    {f.name:<18}",
                                   subsequent_indent=" " * 22)
    return "\n".join(lines) + "\n"


def refuse_unknown(function: str, keywords: dict) -> None:
    """TypeError for keywords ``function`` does not take (as Python says it)."""
    if keywords:
        name = next(iter(keywords))
        raise TypeError(f"{function}() got an unexpected keyword argument {name!r}")


__all__ = ["ALIASES", "KEEP_IN_MEMORY", "OutputOptions", "RunOptions", "describe",
           "field_default", "option", "refuse_unknown", "split_options"]
