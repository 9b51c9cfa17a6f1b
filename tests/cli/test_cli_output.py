"""What the command line prints: --version, and --quiet (nothing but errors, warnings and the
output folder; before, `run --quiet` printed the whole metrics table and the run notes)."""

from __future__ import annotations

import platform
import tomllib
from pathlib import Path

import pytest

from orchestration.cli.main import main

ROOT = Path(__file__).resolve().parents[2]


def test_version_names_the_project_python_and_the_packages_a_run_depends_on(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit:
        main(["--version"])
    assert exit.value.code == 0
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    printed = capsys.readouterr().out
    assert printed == (f"timoshenko-cosim {project} (Python {platform.python_version()}, "
                       f"fmpy {version('fmpy')}, pythonfmu {version('pythonfmu')}, "
                       f"numpy {version('numpy')}, scipy {version('scipy')})\n")


def test_run_quiet_prints_the_folder_alone(fmu_dir, tmp_path, capsys):
    out = tmp_path / "run"
    status = main(["run", "paper", "--stop-time", "0.02", "--no-figures", "--quiet",
                   "--fmu-dir", str(fmu_dir), "--out", str(out)])
    printed = capsys.readouterr()
    assert status == 0, printed.err
    assert (printed.out, printed.err) == (f"results, figures and metrics in {out}/\n", "")
    assert (out / "metrics.json").is_file()


@pytest.mark.slow
def test_compare_quiet_prints_the_folder_alone(fmu_dir, tmp_path, capsys):
    out = tmp_path / "compare"
    status = main(["compare", "--stop-time", "0.02", "--quiet", "--fmu-dir", str(fmu_dir),
                   "--out", str(out)])
    printed = capsys.readouterr()
    assert status == 0, printed.err
    assert printed.err == ""
    assert printed.out == f"figures and metrics in {out}/ (comparison.png, comparison.json)\n"


def test_run_quiet_builds_missing_fmus_without_a_word(tmp_path, capfd):
    """The FMUs a run builds on the way (here into an empty folder, in a subprocess: capfd
    sees its output too) are not announced under --quiet."""
    out = tmp_path / "run"
    status = main(["run", "free", "--stop-time", "0.01", "--no-figures", "--quiet",
                   "--fmu-dir", str(tmp_path / "fmus"), "--out", str(out)])
    printed = capfd.readouterr()
    assert status == 0, printed.err
    assert (printed.out, printed.err) == (f"results, figures and metrics in {out}/\n", "")
    assert (tmp_path / "fmus" / "TimoshenkoArm.fmu").is_file()
