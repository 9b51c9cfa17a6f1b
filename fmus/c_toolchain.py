"""What every C build of the project shares: the folder of fmpy's FMI headers
(:func:`fmi_headers`), the error of a build that cannot be made (:class:`NativeBuildError`) and
the win64 cross compiler (:func:`win64_compiler`, the ``--win64`` option).

The native blocks (``native``) and the status layer compiled into the pythonfmu FMUs
(``status_layer``) both compile against these headers; this module imports nothing of theirs.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

#: the win64 binaries' cross compiler (mingw-w64; Debian's gcc-mingw-w64-x86-64); $CC_WIN64
#: names another
WIN64_CC = "x86_64-w64-mingw32-gcc"


class NativeBuildError(RuntimeError):
    """A native FMU could not be built (no compiler, no headers, an interface the C code does not
    fit, ...)."""


def fmi_headers() -> Path:
    """The folder of fmpy's FMI 2.0 headers (fmi2Functions.h, ...)."""
    import fmpy

    for candidate in sorted(Path(fmpy.__file__).parent.rglob("fmi2Functions.h")):
        if (candidate.parent / "fmi2FunctionTypes.h").is_file():
            return candidate.parent
    raise NativeBuildError(f"no fmi2Functions.h under {Path(fmpy.__file__).parent}")


def win64_compiler() -> str | None:
    """The win64 cross compiler ($CC_WIN64, else :data:`WIN64_CC`) if it is on the PATH."""
    cc = os.environ.get("CC_WIN64") or WIN64_CC
    return cc if shutil.which(cc) else None


def win64_missing() -> str:
    """The one line a build without the cross compiler says (the linux64 binaries are built)."""
    return (f"no win64 binaries: the mingw-w64 compiler {os.environ.get('CC_WIN64') or WIN64_CC} "
            "is not found (Debian: apt install gcc-mingw-w64-x86-64, or set CC_WIN64); the "
            "linux64 ones are built")


def add_win64_argument(parser) -> None:
    """--win64 / --no-win64 (default: where the cross compiler is found), for ``python -m
    fmus.native`` and ``timoshenko-cosim build``."""
    import argparse

    parser.add_argument("--win64", action=argparse.BooleanOptionalAction, default=None,
                        help="also the native FMUs' binaries/win64 DLLs, cross-compiled with "
                             f"{WIN64_CC} ($CC_WIN64): the default where it is found; --win64 "
                             "fails without it, --no-win64 builds linux64 only")
