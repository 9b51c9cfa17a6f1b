"""The sweep's errors: a SPEC that cannot be used, a runner that cannot start."""

from __future__ import annotations


class SweepSpecError(ValueError):
    """The SPEC cannot be used (with the reason)."""


class SweepRunnerError(RuntimeError):
    """The sweep's runner cannot start: the Dask scheduler does not answer, or dask is missing."""

