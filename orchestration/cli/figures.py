"""The ``timoshenko-cosim figures`` subcommand (also ``python -m orchestration.figures``): the
figures redrawn from the folders a run or a sweep wrote, or the comparison of runs.

* a run folder (``signals.csv``; ``profiles.csv``, ``metrics.json``, ``system.ssp``): the
  run's figures as the run drew them (:func:`~orchestration.figures.recorded.read_run`);
* a sweep folder (``results.csv`` and ``spec.toml``): the sweep's figures, as
  ``timoshenko-cosim sweep SPEC --figures-only`` draws them;
* ``--compare`` and two or more run folders (``LABEL=FOLDER`` names a run; default the
  folder's name): one comparison figure, ``comparison.<format>`` in the runs' common parent
  folder (or ``--out``).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..files.lock import OutputFolderError, hold_folder
from ..master.interrupts import DeferredInterrupt
from ..results.files import FIGURE_FORMATS, SIGNALS_FILE
from .options import add_figure_format_option, add_fmu_dir_option, add_wait_option

NAME = "figures"
HELP = "redraw the figures of run or sweep folders, or compare runs (--compare)"
DESCRIPTION = __doc__.split("\n\n")[0]
#: the files that make a sweep folder
SWEEP_FILES = ("results.csv", "spec.toml")


class FolderError(ValueError):
    """A folder given to the command that it cannot draw from (the folder and why)."""


def add_arguments(parser) -> None:
    parser.add_argument("folders", nargs="+", metavar="FOLDER",
                        help="run folders (signals.csv, as `run` writes them) or sweep folders "
                             "(results.csv and spec.toml); with --compare, LABEL=FOLDER names a run")
    parser.add_argument("--compare", action="store_true",
                        help="one figure comparing the runs (two or more) instead of each one's")
    parser.add_argument("--out", type=Path, default=None,
                        help="write here instead of into each folder (several: a subfolder "
                             "each, by name); with --compare the folder of comparison.FORMAT "
                             "(default: the runs' common parent folder) or a .png/.pdf/.svg file")
    add_fmu_dir_option(parser, help="the project's FMUs, for a sweep figure's axis labels")
    add_wait_option(parser)
    add_figure_format_option(parser)


def run(args) -> int:
    """The ``figures`` subcommand: 0 drawn, 2 a folder it cannot draw from, 1 writing failed."""
    from ..files.atomic import describe_os_error
    from ..system.description import SystemDescriptionError
    from ..sweep import SweepSpecError
    from ..figures.recorded import NotARunFolder, RunFileUnreadable

    try:
        written = _compare(args) if args.compare else _redraw_all(args)
    except (FolderError, SweepSpecError, OutputFolderError, SystemDescriptionError,
            NotARunFolder, RunFileUnreadable) as error:
        print(f"error: figures: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # writing the figures (each whole or not at all), a full disk
        print(f"\nFAILED: figures: {describe_os_error(error)}", file=sys.stderr)
        return 1
    for path in written:
        print(f"wrote {path}")
    return 0


def _kind(folder: Path) -> str:
    """"run" or "sweep", or FolderError saying what the folder is not."""
    if (folder / SIGNALS_FILE).is_file():
        return "run"
    if all((folder / name).is_file() for name in SWEEP_FILES):
        return "sweep"
    if not folder.exists():
        raise FolderError(f"{folder}: no such folder")
    if not folder.is_dir():
        raise FolderError(f"{folder}: a file, not a folder")
    if (folder / SWEEP_FILES[0]).is_file():
        raise FolderError(f"{folder}: a sweep folder without its {SWEEP_FILES[1]}: draw it with "
                          "timoshenko-cosim sweep SPEC --out FOLDER --figures-only")
    raise FolderError(f"{folder}: neither a run folder ({SIGNALS_FILE}) nor a sweep folder "
                      f"({' and '.join(SWEEP_FILES)})")


def _redraw_all(args) -> list[Path]:
    folders = [Path(text) for text in args.folders]
    kinds = [_kind(folder) for folder in folders]  # every folder checked before any is drawn
    names = [folder.resolve().name for folder in folders]
    if args.out is not None and len(folders) > 1 and len(set(names)) < len(names):
        raise FolderError(f"--out {args.out} with several folders writes into a subfolder each, "
                          f"named as the folder: two are named {_first_repeated(names)!r}")
    written = []
    for folder, kind, name in zip(folders, kinds, names):
        out = folder if args.out is None else args.out if len(folders) == 1 else args.out / name
        draw = _redraw_run if kind == "run" else _redraw_sweep
        written += draw(folder, out, args)
    return written


def _first_repeated(names: list[str]) -> str:
    return next(name for name in names if names.count(name) > 1)


def _redraw_run(folder: Path, out: Path, args) -> list[Path]:
    from ..results.files import record_files
    from ..figures import read_run, result_figures  # the package's (as the API draws)

    run = read_run(folder)
    with hold_folder(out, task="figures", wait=args.wait_for_lock):
        with DeferredInterrupt():  # Ctrl-C: KeyboardInterrupt after the figures, not in them
            written = result_figures(run, out, figure_format=args.figure_format)
        if out.resolve() == folder.resolve():  # the run's own files (a later run replaces them)
            record_files(out, [path.name for path in written])
    return written


def _redraw_sweep(folder: Path, out: Path, args) -> list[Path]:
    from ..sweep.figures import read_sweep_spec, redraw_sweep_figures

    return redraw_sweep_figures(read_sweep_spec(folder), folder / SWEEP_FILES[0], out,
                                fmu_dir=args.fmu_dir, figure_format=args.figure_format,
                                wait_for_lock=args.wait_for_lock)


def _compare(args) -> list[Path]:
    from ..results.metrics import theta_desired
    from ..results.label import comparison_title
    from ..figures import comparison_figure, read_run  # the package's (as the API draws)
    from ..figures.runs import in_documented_units

    runs = dict(_labelled(text) for text in args.folders)
    if len(runs) < 2:
        raise FolderError(f"--compare needs two or more run folders with distinct labels, got "
                          f"{', '.join(args.folders)}")
    for folder in runs.values():
        if _kind(folder) != "run":
            raise FolderError(f"--compare {folder}: a sweep folder, not a run folder")
    recorded = {label: read_run(folder) for label, folder in runs.items()}
    path = _comparison_path(args, list(runs.values()))
    first = next(iter(recorded.values()))
    with hold_folder(path.parent, task="comparison figure", wait=args.wait_for_lock), \
            DeferredInterrupt():  # Ctrl-C: KeyboardInterrupt after the figure
        return [comparison_figure({label: in_documented_units(run.signals, run.units)
                                   for label, run in recorded.items()}, path,
                                  theta_d=theta_desired(first.parameters),
                                  title=comparison_title({label: run.system
                                                          for label, run in recorded.items()}))]


def _labelled(text: str) -> tuple[str, Path]:
    """(label, folder) of a --compare entry: LABEL=FOLDER, or a folder named by its name."""
    label, separator, folder = text.partition("=")
    if not separator or not label or Path(text).exists():
        return Path(text).resolve().name, Path(text)
    return label, Path(folder)


def _comparison_path(args, folders: list[Path]) -> Path:
    """The comparison figure's file: --out as a file (by its suffix) or folder, else
    comparison.<format> in the runs' common parent folder."""
    if args.out is not None and args.out.suffix.lstrip(".").lower() in FIGURE_FORMATS:
        return args.out
    parent = args.out or Path(os.path.commonpath([folder.resolve().parent for folder in folders]))
    return parent / f"comparison.{args.figure_format}"


def main(argv: list[str] | None = None) -> int:
    """``python -m orchestration.figures``: the ``figures`` subcommand."""
    parser = argparse.ArgumentParser(prog="python -m orchestration.figures", description=HELP)
    add_arguments(parser)
    args = parser.parse_args(argv)
    return run(args)


__all__ = ["DESCRIPTION", "FolderError", "HELP", "NAME", "add_arguments", "main", "run"]
