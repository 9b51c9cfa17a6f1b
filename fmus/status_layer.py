"""The FMI status layer of the pythonfmu FMUs: their binary, over pythonfmu's own.

pythonfmu 0.7's C wrapper (``libpythonfmu-export.so``) returns fmi2OK from every call that does
not raise (an exception becomes fmi2Fatal), and passes log messages to the host only for an
instance created with ``loggingOn = fmi2True``: a bad parameter of a Python block was logged to
nobody and reported by nothing but a discarded first step. ``status_layer.c`` (compiled here,
when an FMU is built) becomes ``binaries/<platform>/<modelIdentifier>.so`` and forwards every
call to pythonfmu's unchanged library, moved beside it as ``libpythonfmu-export.so``: errors and
warnings reach the host's logger whatever ``loggingOn`` is, and a call that logged an error
returns fmi2Error (the adapter logs at error level exactly when it refuses a call), as the C
twins do. Linux x86-64 only; elsewhere, and where no C compiler is found (one warning), the FMU
keeps pythonfmu's binary as it is.
"""

from __future__ import annotations

import functools
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from .c_toolchain import NativeBuildError, fmi_headers

SOURCE = Path(__file__).resolve().with_name("status_layer.c")
#: the name pythonfmu's library gets beside the layer (status_layer.c loads it by this name)
PYTHONFMU_LIBRARY = "libpythonfmu-export.so"
PLATFORM = "linux64"
CFLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
          "-fvisibility=hidden")


class StatusLayerError(NativeBuildError):
    """The status layer could not be compiled (no C compiler, a compile error)."""


def supported() -> bool:
    """Whether the layer is built here (the platform of the FMU's ``linux64`` binary)."""
    return platform.system() == "Linux" and platform.machine().lower() in ("x86_64", "amd64")


@functools.lru_cache(maxsize=None)
def _compiled(cc: str, source_digest: bytes) -> bytes:
    """The layer compiled by ``cc`` (cached per process and source)."""
    if shutil.which(cc) is None:
        raise StatusLayerError(f"C compiler {cc!r} not found: the pythonfmu FMUs' status layer "
                               "(fmus/status_layer.c) is compiled when they are built; install "
                               "gcc, or set CC")
    with tempfile.TemporaryDirectory(prefix="timoshenko_layer_") as staging:
        library = Path(staging) / "layer.so"
        command = [cc, *CFLAGS, f"-I{fmi_headers()}", "-o", str(library), str(SOURCE),
                   "-ldl", "-lpthread"]
        completed = subprocess.run(command, capture_output=True, text=True)
        if completed.returncode != 0:
            raise StatusLayerError(f"compiling the status layer failed:\n$ {' '.join(command)}\n"
                                   f"{completed.stdout}{completed.stderr}")
        return library.read_bytes()


def layer_library(cc: str | None = None) -> bytes:
    """The compiled layer (a shared library), by ``cc`` (default $CC or gcc)."""
    return _compiled(cc or os.environ.get("CC") or "gcc", SOURCE.read_bytes())


def add_status_layer(fmu: Path, model_identifier: str, cc: str | None = None) -> None:
    """Put the layer into the built ``fmu`` (rewritten in place, whole or not at all): pythonfmu's
    ``binaries/linux64/<model_identifier>.so`` becomes ``libpythonfmu-export.so`` beside it,
    the layer takes its name. Nothing is done where the layer is not :func:`supported`."""
    if not supported():
        return
    compiler = cc or os.environ.get("CC") or "gcc"
    if shutil.which(compiler) is None:  # the FMU still runs: pythonfmu's binary, as it is
        _warn_no_compiler(compiler)
        return
    library = layer_library(compiler)
    binary = f"binaries/{PLATFORM}/{model_identifier}.so"
    moved = f"binaries/{PLATFORM}/{PYTHONFMU_LIBRARY}"
    partial = fmu.with_name(fmu.name + ".layer.partial")
    try:
        with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(partial, "w") as target:
            names = source.namelist()
            if binary not in names or moved in names:
                raise StatusLayerError(f"{fmu}: expected pythonfmu's {binary} (and no {moved})")
            for info in source.infolist():
                data = source.read(info)
                if info.filename == binary:
                    renamed = zipfile.ZipInfo(moved, info.date_time)
                    renamed.compress_type, renamed.external_attr = (info.compress_type,
                                                                    info.external_attr)
                    target.writestr(renamed, data)
                    layer = zipfile.ZipInfo(binary, info.date_time)
                    layer.compress_type, layer.external_attr = (info.compress_type,
                                                                info.external_attr)
                    target.writestr(layer, library)
                else:
                    target.writestr(info, data)
        os.replace(partial, fmu)
    finally:
        partial.unlink(missing_ok=True)


@functools.lru_cache(maxsize=None)
def _warn_no_compiler(compiler: str) -> None:
    """Say once per process that the FMUs are built without the layer, and what that means."""
    print(f"warning: C compiler {compiler!r} not found: the pythonfmu FMUs are built without "
          "their status layer (fmus/status_layer.c), so a refused parameter or call is "
          "reported only to hosts that enable debug logging, and fails later; install gcc "
          "(or set CC) and build again", file=sys.stderr)
