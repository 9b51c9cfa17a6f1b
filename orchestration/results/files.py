"""The files a run writes into its output folder, and the rules for writing them there.

A run's folder holds only that run's result files and the user's other files. Which files this
project wrote is in the folder's manifest (:data:`MANIFEST_FILE`: each file's size and SHA-256,
written when the run ends; while it runs, the list of the files it may write). A file of a
run's name that is not in the manifest, or has changed since, is the user's: it is replaced
only with ``overwrite`` (``--overwrite``), else the run stops before it touches anything
(:class:`UserFilesInTheWay`). The run holds the folder's lock (:mod:`orchestration.files.lock`)
from the check to its end.

A previous run's files give way to the new run's only once the new run has written one: when
the run claims the folder they are moved aside into :data:`PREVIOUS_FOLDER` (a rename, in the
folder itself); a run refused by its checks (it wrote nothing) puts them back as they were, a
run that started (also one that fails later, or is interrupted: its partial results are kept)
removes them when it ends. A run killed in between is settled by the next claim of the folder
the same way.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from pathlib import Path

from ..files.atomic import file_digest, write_atomic
from ..files.lock import OutputFolderError, hold_folder

SIGNALS_FILE = "signals.csv"
PROFILES_FILE = "profiles.csv"
METRICS_FILE = "metrics.json"
#: the system that ran, self-contained (its FMUs inside): it reruns wherever the folder goes
SYSTEM_FILE = "system.ssp"
#: what runs before the SSP sandbox wrote instead (an .ssd pointing at the FMUs' folder)
_OLD_SYSTEM_FILE = "system.ssd"
#: file formats of the figures (``--figure-format``), the default first
FIGURE_FORMATS = ("png", "pdf", "svg")
#: figure -> file name without suffix of the run figures written by orchestration.figures
FIGURE_NAMES = {"gamma": "gamma_surface", "alpha": "alpha_surface", "theta": "theta",
                "channels": "channels", "estimates": "estimates", "energy": "energy",
                "outputs": "outputs"}  # outputs: the generic figure of a system without the arm
#: the figure of a system without the arm (orchestration.system.arm); a run of the arm makes the others
GENERIC_FIGURE = "outputs"
#: the figures a run of the arm can make (the paper run makes them all)
ARM_FIGURES = tuple(key for key in FIGURE_NAMES if key != GENERIC_FIGURE)
#: figure -> file name of the run figures in the default format (PNG)
FIGURE_FILES = {key: f"{name}.{FIGURE_FORMATS[0]}" for key, name in FIGURE_NAMES.items()}
#: every file a run may write into its output folder (its figures in any format)
RUN_FILES = (SIGNALS_FILE, PROFILES_FILE, METRICS_FILE, SYSTEM_FILE, _OLD_SYSTEM_FILE,
             *(f"{name}.{suffix}" for name in FIGURE_NAMES.values() for suffix in FIGURE_FORMATS))
MANIFEST_FILE = ".timoshenko-cosim-run.json"
#: where a claimed folder keeps the previous run's files until the new run has written one
PREVIOUS_FOLDER = ".timoshenko-cosim-previous"
_PENDING = None  # a manifest entry of a file that a run is writing (no hash yet)


class UserFilesInTheWay(OutputFolderError):
    """Files of a run's names in the output folder that this project did not write."""

    def __init__(self, folder: Path, names: list[str]):
        self.folder, self.names = folder, names
        super().__init__(
            f"{folder} holds {', '.join(names)}, not written by a run of timoshenko-cosim (or "
            f"changed since): a run would replace {'it' if len(names) == 1 else 'them'}; pass "
            "--overwrite (API: overwrite=True) to replace, or choose another output folder")


def read_manifest(folder: Path) -> dict:
    """file name -> {size, sha256} (or None while a run writes it); {} without a manifest."""
    try:
        files = json.loads((folder / MANIFEST_FILE).read_text()).get("files", {})
    except (OSError, ValueError, AttributeError):
        return {}
    return files if isinstance(files, dict) else {}


def _write_manifest(folder: Path, files: dict) -> None:
    """Whole or not at all (on a full disk the previous manifest stays as it was)."""
    write_atomic(folder / MANIFEST_FILE, json.dumps(
        {"written_by": "timoshenko-cosim", "files": files}, indent=1, sort_keys=True) + "\n")


def _is_ours(path: Path, entry) -> bool:
    if entry is _PENDING:
        return True  # a run that did not end (killed) was writing it
    if not isinstance(entry, dict) or entry.get("size") != path.stat().st_size:
        return False
    return file_digest(path) == entry


def user_files(folder: Path, names=RUN_FILES) -> list[str]:
    """The file names of ``names`` (default: a run's) in ``folder`` that no run of this project
    wrote as they are."""
    manifest = read_manifest(folder)
    return [name for name in names if (folder / name).is_file()
            and (name not in manifest or not _is_ours(folder / name, manifest[name]))]


def _digests(folder: Path, names) -> dict:
    return {name: file_digest(folder / name) for name in names if (folder / name).is_file()}


def record_files(folder: Path | str, names) -> None:
    """Enter the files ``names`` of ``folder`` into its manifest, as they are now."""
    folder = Path(folder)
    _write_manifest(folder, {**read_manifest(folder), **_digests(folder, names)})


@contextlib.contextmanager
def run_folder(folder: Path | str | None, *, overwrite: bool = False, wait: bool = False,
               task: str = "", names=RUN_FILES):
    """Claim ``folder`` for a run: hold its lock, check the files of ``names`` there (default:
    a run's, :data:`RUN_FILES`) and move the previous run's aside; at the end (also on failure
    or interruption) keep them or the new run's (module doc) and record the files the run left
    there. ``folder`` None: nothing to do."""
    if folder is None:
        yield None
        return
    folder = Path(folder)
    names = tuple(names)
    with hold_folder(folder, task=task, wait=wait):
        _settle(folder, names)  # what a run killed before it ended left
        in_the_way = user_files(folder, names)
        if in_the_way and not overwrite:
            raise UserFilesInTheWay(folder, in_the_way)
        _move_aside(folder, names)
        try:
            yield folder
        except BaseException:
            with contextlib.suppress(OSError):  # a full disk: never over the run's own error
                _settle(folder, names)
            raise
        _settle(folder, names)


def _move_aside(folder: Path, names: tuple) -> None:
    """Move the files of ``names`` into :data:`PREVIOUS_FOLDER` with a copy of the manifest,
    then mark every name as being written (the files of a run killed while it writes stay the
    project's). In this order a kill at any point leaves what :func:`_settle` needs."""
    previous = folder / PREVIOUS_FOLDER
    previous.mkdir()
    if (folder / MANIFEST_FILE).is_file():
        shutil.copy2(folder / MANIFEST_FILE, previous / MANIFEST_FILE)
    for name in names:
        with contextlib.suppress(FileNotFoundError):
            os.rename(folder / name, previous / name)
    _write_manifest(folder, dict.fromkeys(names, _PENDING))


def _settle(folder: Path, names: tuple) -> None:
    """End a claim of ``folder`` (of a run that ended, or was killed): if the run wrote none of
    ``names``, put the previous files and manifest back as they were; else remove the previous
    files and record the run's. Nothing to do without :data:`PREVIOUS_FOLDER`."""
    previous = folder / PREVIOUS_FOLDER
    if not previous.is_dir():
        return
    if any((folder / name).is_file() for name in names):
        shutil.rmtree(previous)
        _write_manifest(folder, _digests(folder, names))
        return
    for name in names:
        with contextlib.suppress(FileNotFoundError):
            os.rename(previous / name, folder / name)
    if (previous / MANIFEST_FILE).is_file():
        os.replace(previous / MANIFEST_FILE, folder / MANIFEST_FILE)
    else:
        (folder / MANIFEST_FILE).unlink(missing_ok=True)
    shutil.rmtree(previous)


__all__ = ["ARM_FIGURES", "GENERIC_FIGURE", "FIGURE_FILES", "FIGURE_FORMATS", "FIGURE_NAMES", "MANIFEST_FILE", "METRICS_FILE", "PROFILES_FILE", "RUN_FILES",
           "SIGNALS_FILE", "SYSTEM_FILE", "PREVIOUS_FOLDER", "UserFilesInTheWay", "read_manifest", "record_files",
           "run_folder", "user_files"]
