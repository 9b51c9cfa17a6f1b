"""The files a run writes into its output folder, and the rules for writing them there.

A run's folder holds only that run's result files: before a run writes, the files of a
previous run of this project (:data:`RUN_FILES`) are removed, the user's other files are kept.
Which files this project wrote is in the folder's manifest (:data:`MANIFEST_FILE`: each file's
size and SHA-256, written when the run ends; while it runs, the list of the files it may
write). A file of a run's name that is not in the manifest, or has changed since, is the
user's: it is replaced only with ``overwrite`` (``--overwrite``), else the run stops before it
writes anything (:class:`UserFilesInTheWay`). The run holds the folder's lock
(:mod:`orchestration.outlock`) from the check to its end.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path

from .outlock import OutputFolderError, hold_folder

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
                "channels": "channels", "estimates": "estimates", "energy": "energy"}
#: figure -> file name of the run figures in the default format (PNG)
FIGURE_FILES = {key: f"{name}.{FIGURE_FORMATS[0]}" for key, name in FIGURE_NAMES.items()}
#: every file a run may write into its output folder (its figures in any format)
RUN_FILES = (SIGNALS_FILE, PROFILES_FILE, METRICS_FILE, SYSTEM_FILE, _OLD_SYSTEM_FILE,
             *(f"{name}.{suffix}" for name in FIGURE_NAMES.values() for suffix in FIGURE_FORMATS))
MANIFEST_FILE = ".timoshenko-cosim-run.json"
_PENDING = None  # a manifest entry of a file that a run is writing (no hash yet)


class UserFilesInTheWay(OutputFolderError):
    """Files of a run's names in the output folder that this project did not write."""

    def __init__(self, folder: Path, names: list[str]):
        self.folder, self.names = folder, names
        super().__init__(
            f"{folder} holds {', '.join(names)}, not written by a run of timoshenko-cosim (or "
            f"changed since): a run would replace {'it' if len(names) == 1 else 'them'}; pass "
            "--overwrite (API: overwrite=True) to replace, or choose another output folder")


def _digest(path: Path) -> dict:
    sha = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            sha.update(block)
    return {"size": path.stat().st_size, "sha256": sha.hexdigest()}


def read_manifest(folder: Path) -> dict:
    """file name -> {size, sha256} (or None while a run writes it); {} without a manifest."""
    try:
        files = json.loads((folder / MANIFEST_FILE).read_text()).get("files", {})
    except (OSError, ValueError, AttributeError):
        return {}
    return files if isinstance(files, dict) else {}


def _write_manifest(folder: Path, files: dict) -> None:
    temporary = folder / (MANIFEST_FILE + ".tmp")
    try:
        temporary.write_text(json.dumps({"written_by": "timoshenko-cosim", "files": files},
                                        indent=1, sort_keys=True) + "\n")
    except OSError:  # e.g. a full disk: the previous manifest stays as it was
        temporary.unlink(missing_ok=True)
        raise
    os.replace(temporary, folder / MANIFEST_FILE)


def _is_ours(path: Path, entry) -> bool:
    if entry is _PENDING:
        return True  # a run that did not end (killed) was writing it
    if not isinstance(entry, dict) or entry.get("size") != path.stat().st_size:
        return False
    return _digest(path) == entry


def user_files(folder: Path) -> list[str]:
    """The run file names in ``folder`` that no run of this project wrote as they are."""
    manifest = read_manifest(folder)
    return [name for name in RUN_FILES if (folder / name).is_file()
            and (name not in manifest or not _is_ours(folder / name, manifest[name]))]


def _digests(folder: Path, names) -> dict:
    return {name: _digest(folder / name) for name in names if (folder / name).is_file()}


def record_files(folder: Path | str, names) -> None:
    """Enter the files ``names`` of ``folder`` into its manifest, as they are now."""
    folder = Path(folder)
    _write_manifest(folder, {**read_manifest(folder), **_digests(folder, names)})


@contextlib.contextmanager
def run_folder(folder: Path | str | None, *, overwrite: bool = False, wait: bool = False,
               task: str = ""):
    """Claim ``folder`` for a run: hold its lock, check and clear the previous run's files,
    and at the end (also on failure or interruption) record the files the run left there.
    ``folder`` None: nothing to do."""
    if folder is None:
        yield None
        return
    folder = Path(folder)
    with hold_folder(folder, task=task, wait=wait):
        in_the_way = user_files(folder)
        if in_the_way and not overwrite:
            raise UserFilesInTheWay(folder, in_the_way)
        _write_manifest(folder, dict.fromkeys(RUN_FILES, _PENDING))
        for name in RUN_FILES:
            with contextlib.suppress(FileNotFoundError):
                (folder / name).unlink()
        try:
            yield folder
        except BaseException:  # the folder holds no run file but this run's
            with contextlib.suppress(OSError):  # a full disk: never over the run's own error
                _write_manifest(folder, _digests(folder, RUN_FILES))
            raise
        _write_manifest(folder, _digests(folder, RUN_FILES))


def add_figure_format_option(parser) -> None:
    """--figure-format, the one definition for run, compare, sweep and reproduce."""
    parser.add_argument("--figure-format", choices=FIGURE_FORMATS, default=FIGURE_FORMATS[0],
                        help=f"file format of the figures (default {FIGURE_FORMATS[0]}; "
                             "PNG at 200 dpi, PDF and SVG as vector graphics)")


__all__ = ["FIGURE_FILES", "FIGURE_FORMATS", "FIGURE_NAMES", "add_figure_format_option", "MANIFEST_FILE", "METRICS_FILE", "PROFILES_FILE", "RUN_FILES",
           "SIGNALS_FILE", "SYSTEM_FILE", "UserFilesInTheWay", "read_manifest", "record_files",
           "run_folder", "user_files"]
