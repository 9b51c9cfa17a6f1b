"""An FMU's model description as the master sees it, read once per version of the file.

fmpy reads the ``modelDescription.xml``; an FMI 3.0 description is turned into the master's
view of it (its kinds and array elements, :mod:`~orchestration.system.fmi3_description`). The system
reader and writer (``ssp``), the checks, the master and the command line all read model
descriptions here; this module imports nothing of theirs (``checks`` re-exports its functions).
"""

from __future__ import annotations

import functools
import os

from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from . import fmi3_description

#: the file in a pythonfmu FMU's resources that names its entry module (what makes it one)
SLAVE_MODULE_FILE = "slavemodule.txt"


def read_description(path) -> ModelDescription:
    """fmpy's model description of the FMU file ``path``, read once per version of the file
    (its size and modification time: a run reads each FMU's three times, ~0.7 ms each); the
    object is shared, never change it."""
    status = os.stat(path)
    return _read_description(os.path.abspath(path), status.st_mtime_ns, status.st_size)


def component_description(path, parameters: dict) -> ModelDescription:
    """:func:`read_description` of a component's FMU with its bindings ``parameters``: an
    FMI 3.0 view's arrays sized by the structural parameters it binds (the same object for the
    same file version and values)."""
    md = read_description(path)
    found = fmi3_description.layout(md)
    if found is None or not found.structural:
        return md
    values = {n: v for n, v in parameters.items() if n in found.structural
              and isinstance(v, (int, float)) and not isinstance(v, bool) and float(v).is_integer()}
    return fmi3_description.sized(md, values)


@functools.lru_cache(maxsize=64)
def _read_description(path: str, mtime_ns: int, size: int) -> ModelDescription:
    md = read_model_description(path, validate=False)
    # FMI 3.0: the master's view (kinds, array elements), ``fmi3_description``
    return fmi3_description.master_view(md) if fmi3_description.is_fmi3(md) else md
