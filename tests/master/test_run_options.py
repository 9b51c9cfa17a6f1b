"""One RunOptions (and OutputOptions) from the command line and the API down to the master
(``orchestration.master.options``): each bad value refused naming the option, the value and
what is allowed; the flat keywords and the object give the same run; ``--ordering`` and
``--algorithm``, a SPEC's ``ordering`` and ``algorithm`` the same; the command line's run
options are the fields'."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orchestration.api import compare_systems, prepare_system, simulate_system
from orchestration.cli.main import main, make_parser, subcommand_parsers
from orchestration.cli.run_options import cli_fields, help_text, output_options, run_options
from orchestration.master import algorithms
from orchestration.master.options import KEEP_IN_MEMORY, OutputOptions, RunOptions
from orchestration.master.simulation import simulate
from orchestration.sweep.errors import SweepSpecError
from orchestration.sweep.points import make_tasks
from orchestration.sweep.spec import parse_spec
from orchestration.system import defaults
from orchestration.system.builtin import builtin_system

STOP = 0.05  # [s]: 50 steps of the paper's loop


@pytest.mark.parametrize("cls, name, value, allowed", [
    (RunOptions, "stop_time", float("nan"), "finite number"),
    (RunOptions, "stop_time", "10", "finite number"),
    (RunOptions, "step", 0.0, "finite number > 0"),
    (RunOptions, "step", -1e-3, "finite number > 0"),
    (RunOptions, "output_interval", float("inf"), "finite number > 0"),
    (RunOptions, "profile_interval", True, "finite number > 0"),
    (RunOptions, "algorithm", "sideways", "gauss-seidel, jacobi"),
    (RunOptions, "stepping", "fast", "auto, compiled, python"),
    (RunOptions, "blocks", "c", "python, native"),
    (RunOptions, "envelope", 3, "'off'"),
    (RunOptions, "record", "plant.*", "list of fnmatch patterns"),
    (RunOptions, "time_calls", 1, "True or False"),
    (RunOptions, "progress", "yes", "True or False"),
    (RunOptions, "keep_in_memory", -1, "bytes >= 0"),
    (OutputOptions, "figure_format", "jpg", "png, pdf, svg"),
    (OutputOptions, "figures", None, "True or False"),
    (OutputOptions, "overwrite", "no", "True or False"),
    (OutputOptions, "wait_for_lock", 0, "True or False"),
    (OutputOptions, "out_dir", 3, "folder path"),
])
def test_a_bad_value_is_refused_naming_the_option_the_value_and_what_is_allowed(
        cls, name, value, allowed):
    with pytest.raises(ValueError) as raised:
        cls(**{name: value})
    message = str(raised.value)
    assert name in message and repr(value) in message and allowed in message, message


def test_the_defaults_are_those_of_the_defaults_module():
    options, output = RunOptions(), OutputOptions()
    assert (options.stop_time, options.step) == (None, None)  # the system's own
    assert (options.output_interval, options.profile_interval) == (defaults.OUTPUT_INTERVAL,
                                                                  defaults.PROFILE_INTERVAL)
    assert (options.algorithm, options.stepping, options.blocks) == (
        defaults.ALGORITHM, defaults.STEPPING, defaults.BLOCK_SET) == ("gauss-seidel", "auto",
                                                                       "python")
    assert options.keep_in_memory == KEEP_IN_MEMORY == 4 * 2 ** 20
    assert (output.out_dir, output.figures, output.figure_format) == (None, True, "png")
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.step = 1e-3


def _assert_same_signals(a, b) -> None:
    assert a.dtype.names == b.dtype.names
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_the_flat_keywords_and_the_object_give_the_same_run(fmu_dir):
    flat = simulate_system("paper", fmu_dir=fmu_dir, stop_time=STOP, step=5e-4,
                           output_interval=1e-3, ordering="jacobi", stepping="python",
                           figures=False)
    given = simulate_system("paper", fmu_dir=fmu_dir, options=RunOptions(
        stop_time=STOP, step=5e-4, output_interval=1e-3, algorithm="jacobi", stepping="python"),
        output=OutputOptions(figures=False))
    _assert_same_signals(flat.result.signals, given.result.signals)
    assert len(flat.result.signals) == 51  # every 1 ms of 50 ms, and t = 0
    assert flat.result.ordering == given.result.ordering == "jacobi"
    assert str(flat.label) == str(given.label) == "paper (--stop-time 0.05 --step 0.0005 " \
                                                  "--ordering jacobi)"
    with prepare_system("paper", fmu_dir=fmu_dir) as paper:
        prepared = paper.simulate(options=RunOptions(stop_time=STOP, step=5e-4,
                                                     output_interval=1e-3, algorithm="jacobi"))
        _assert_same_signals(flat.result.signals, prepared.result.signals)
        with pytest.raises(ValueError, match="blocks = 'native': the system was prepared with "
                                             "blocks 'python'"):
            paper.simulate(blocks="native")
    system = builtin_system("paper", fmu_dir, STOP)
    master_flat = simulate(system, step=5e-4, algorithm="jacobi", stepping="python")
    master_given = simulate(system, RunOptions(step=5e-4, algorithm="jacobi", stepping="python",
                                               output_interval=None, profile_interval=None))
    _assert_same_signals(master_flat.signals, master_given.signals)
    assert len(master_flat.signals) == 101  # the master's own default: every step
    np.testing.assert_array_equal(master_flat.signals["plant.theta"][::2],
                                  flat.result.signals["plant.theta"])


def test_an_option_given_twice_or_unknown_is_a_type_error_naming_it(fmu_dir):
    with pytest.raises(TypeError, match=r"simulate_system\(\) got step= and options="):
        simulate_system("paper", fmu_dir=fmu_dir, step=1e-3, options=RunOptions())
    with pytest.raises(TypeError, match=r"simulate_system\(\) got figures= and output="):
        simulate_system("paper", fmu_dir=fmu_dir, figures=False, output=OutputOptions())
    with pytest.raises(TypeError, match=r"got both ordering= and algorithm="):
        simulate_system("paper", fmu_dir=fmu_dir, ordering="jacobi", algorithm="jacobi")
    with pytest.raises(TypeError, match=r"simulate\(\) got stepping= and options="):
        simulate(builtin_system("paper", fmu_dir, STOP), RunOptions(), stepping="python")
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'stpe'"):
        simulate_system("paper", fmu_dir=fmu_dir, stpe=1e-3)
    with pytest.raises(TypeError, match=r"compare_systems\(\) got envelope= and options="):
        compare_systems(None, fmu_dir=fmu_dir, envelope="off", options=RunOptions())


def _run_parser():
    return subcommand_parsers()["run"]


def test_ordering_and_algorithm_on_the_command_line_are_one_option(fmu_dir, tmp_path):
    parser = make_parser()
    by_old = run_options(parser.parse_args(["run", "--ordering", "jacobi"]))
    by_new = run_options(parser.parse_args(["run", "--algorithm", "jacobi"]))
    assert by_old == by_new == RunOptions(algorithm="jacobi", progress=True)
    action = next(a for a in _run_parser()._actions if "--algorithm" in a.option_strings)
    assert action.option_strings == ["--algorithm", "--ordering"]
    assert tuple(action.choices) == algorithms.names()
    runs = {}
    for flag in ("--ordering", "--algorithm"):
        out = tmp_path / flag.strip("-")
        assert main(["run", "paper", "--quiet", "--no-figures", "--fmu-dir", str(fmu_dir),
                     "--stop-time", "0.02", flag, "jacobi", "--out", str(out)]) == 0
        runs[flag] = (out / "signals.csv").read_bytes()
    assert runs["--ordering"] == runs["--algorithm"]


def test_a_spec_with_algorithm_or_ordering_gives_the_same_points(tmp_path):
    spec = {"system": "paper", "parameters": {"controller.k1": [50.0, 60.0]}}
    old = make_tasks(parse_spec({**spec, "ordering": "jacobi"}), tmp_path)
    new = make_tasks(parse_spec({**spec, "algorithm": "jacobi"}), tmp_path)
    default = make_tasks(parse_spec(spec), tmp_path)
    assert [t.point_id for t in old] == [t.point_id for t in new]
    assert [t.options for t in old] == [t.options for t in new]
    assert {t.options.algorithm for t in new} == {"jacobi"}
    assert not {t.point_id for t in new} & {t.point_id for t in default}  # the id names it
    with pytest.raises(SweepSpecError, match="give 'algorithm' or its former name 'ordering'"):
        parse_spec({**spec, "ordering": "jacobi", "algorithm": "jacobi"})
    with pytest.raises(SweepSpecError, match="SPEC: algorithm must be 'gauss-seidel' or "):
        parse_spec({**spec, "algorithm": "sideways"})


def test_the_command_lines_run_options_are_the_fields():
    """Every field the command line offers has its flag (its name, ``--no-`` for an inverted
    flag), default and help from the field; nothing given is RunOptions' defaults."""
    commands = subcommand_parsers()
    run = {flag: a for a in commands["run"]._actions for flag in a.option_strings}
    offered = cli_fields()
    assert {f.name for f in offered} >= {"stop_time", "step", "output_interval",
                                         "profile_interval", "algorithm", "stepping", "blocks",
                                         "envelope", "figures", "overwrite"}
    for f in offered:
        cli = f.metadata["cli"]
        flag = ("--no-" if cli.get("invert") else "--") + f.name.replace("_", "-")
        assert flag == cli["flag"] and flag in run, flag
        action = run[flag]
        assert action.help == help_text(f) and f.metadata["doc"], flag
        default = f.default_factory() if f.default is dataclasses.MISSING else f.default
        assert action.default in ((not default) if cli.get("invert") else default,
                                  cli.get("given", default)), flag
    for name in ("run", "compare"):  # nothing given: the defaults (progress: not --quiet)
        args = make_parser().parse_args([name, "--quiet"])
        assert run_options(args) == RunOptions()
        assert output_options(args, None) == OutputOptions()
    # a field's help names its default where the template says so
    assert run["--output-interval"].help.startswith(
        f"signal recording interval [s] (default {defaults.OUTPUT_INTERVAL:g};")
    assert "gauss-seidel: " in run["--ordering"].help and "(default)" in run["--ordering"].help


@pytest.mark.parametrize("key, value, bad, refused", [
    ("extrapolation", 1, 3, r"SPEC: extrapolation = 3; allowed: 0, 1, 2"),
    ("corrections", 2, 11, r"SPEC: corrections = 11; allowed: a whole number")])
def test_a_spec_key_of_the_loop_is_checked_and_names_its_points(tmp_path, key, value, bad,
                                                                refused):
    """extrapolation and corrections: a SPEC key each, checked as RunOptions checks it,
    refused with the sequential algorithm, and part of each point's identity."""
    spec = {"system": "paper", "parameters": {"controller.k1": [50.0, 60.0]}}
    changed = make_tasks(parse_spec({**spec, key: value}), tmp_path)
    default = make_tasks(parse_spec(spec), tmp_path)
    assert {getattr(t.options, key) for t in changed} == {value}
    assert not {t.point_id for t in changed} & {t.point_id for t in default}
    with pytest.raises(SweepSpecError, match=refused):
        parse_spec({**spec, key: bad})
    with pytest.raises(SweepSpecError, match="with algorithm = 'sequential'"):
        parse_spec({**spec, key: value, "algorithm": "sequential"})
