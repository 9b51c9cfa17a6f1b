"""What every C build of the project shares: the folder of fmpy's FMI headers
(:func:`fmi_headers`) and the error of a build that cannot be made (:class:`NativeBuildError`).

The native blocks (``native``) and the status layer compiled into the pythonfmu FMUs
(``status_layer``) both compile against these headers; this module imports nothing of theirs.
"""

from __future__ import annotations

from pathlib import Path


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
