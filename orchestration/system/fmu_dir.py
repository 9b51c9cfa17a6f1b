"""The folder of the project's FMUs (``--fmu-dir``, default ``build/fmus``): which FMUs the project
built there, and what a run of a built-in system may build there.

``timoshenko-cosim build --out DIR`` records each FMU it writes in DIR's manifest
(:data:`BUILD_MANIFEST`: size and SHA-256 of each file). :func:`ensure_fmus`, which the built-in
systems call, then

* builds the project's FMUs missing from DIR, those only, into DIR;
* rebuilds an FMU of its own (in the manifest and unchanged since) that is older than the
  sources in ``fmus/``;
* never replaces any other file: an FMU of a project name that the project did not write there
  (a user's own build, a modified plant, a build from before the manifest) is used as it is;
  when it is older than the sources, a note on stderr says so, once per process.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from ..files.atomic import file_digest, write_atomic

#: the manifest of the FMUs `timoshenko-cosim build` wrote into a folder
BUILD_MANIFEST = ".timoshenko-cosim-fmus.json"
#: the folder of the sources the project's FMUs are built from
SOURCES = Path(__file__).resolve().parents[2] / "fmus"

#: the --fmu-dir option's help, for every command that runs the built-in systems
FMU_DIR_HELP = ("folder of the project's FMUs for the built-in systems (default build/fmus): the "
                "missing ones are built there, the project's own builds there (by "
                "timoshenko-cosim build) rebuilt when older than the sources; any other .fmu of "
                "a project name is used as it is, never replaced (a note says when it is older "
                "than the sources)")

_NOTED: set[Path] = set()  # the user's stale FMUs already mentioned in this process


def own_builds(folder: Path | str) -> dict:
    """file name -> {size, sha256} of the FMUs the project built into ``folder`` ({} if none)."""
    try:
        files = json.loads((Path(folder) / BUILD_MANIFEST).read_text()).get("files", {})
    except (OSError, ValueError, AttributeError):
        return {}
    return files if isinstance(files, dict) else {}


def record_builds(folder: Path | str, paths) -> None:
    """Enter the FMU files ``paths`` (in ``folder``) into its manifest as they are now."""
    folder = Path(folder)
    files = {**own_builds(folder), **{Path(p).name: file_digest(p) for p in paths}}
    write_atomic(folder / BUILD_MANIFEST, json.dumps(
        {"written_by": "timoshenko-cosim build", "files": files}, indent=1, sort_keys=True) + "\n")


def is_own_build(path: Path, builds: dict) -> bool:
    """Whether the file ``path`` is as the project's build wrote it (``builds``: own_builds)."""
    entry = builds.get(path.name)
    return (isinstance(entry, dict) and entry.get("size") == path.stat().st_size
            and file_digest(path) == entry)


def newest_source_time() -> float:
    """The modification time of the newest source of the FMUs [s since the epoch]."""
    return max((p.stat().st_mtime for p in SOURCES.rglob("*.py")), default=0.0)


#: whether ensure_fmus says what it builds (the command line's --quiet turns it off: errors only)
announce_builds: bool = True


def ensure_fmus(fmu_dir: Path | str, identifiers=None) -> Path:
    """Make ``fmu_dir`` hold the project's FMUs (``identifiers``: default every built-in
    system's): build the missing ones and rebuild the project's own builds older than the
    sources, in a subprocess (so this process never imports the bundles it loads as FMUs);
    use any other file as it is (module doc). Returns ``fmu_dir``."""
    from .builtin import model_identifiers

    fmu_dir = Path(fmu_dir)
    builds, newest = own_builds(fmu_dir), newest_source_time()
    missing, stale = [], []
    for identifier in identifiers or model_identifiers():
        fmu = fmu_dir / f"{identifier}.fmu"
        if not fmu.is_file():
            missing.append(identifier)
        elif fmu.stat().st_mtime < newest:
            if is_own_build(fmu, builds):
                stale.append(identifier)
            elif fmu.resolve() not in _NOTED:
                _NOTED.add(fmu.resolve())
                print(f"note: using {fmu} as it is: it is older than the sources in {SOURCES}, "
                      "and not as `timoshenko-cosim build` wrote it there, so it is never "
                      f"replaced; to rebuild it: timoshenko-cosim build --out {fmu_dir} "
                      f"{identifier}", file=sys.stderr)
    if missing or stale:
        why = ", ".join([*(f"{i} (missing)" for i in missing),
                         *(f"{i} (older than the sources)" for i in stale)])
        if announce_builds:
            print(f"building into {fmu_dir}: {why} ...", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "--out",
                        str(fmu_dir), *missing, *stale], check=True,
                       stdout=None if announce_builds else subprocess.DEVNULL)
    return fmu_dir


__all__ = ["BUILD_MANIFEST", "FMU_DIR_HELP", "ensure_fmus", "is_own_build", "newest_source_time", "own_builds",
           "record_builds"]
