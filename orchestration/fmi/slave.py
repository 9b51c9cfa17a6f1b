"""fmpy's ``FMU2Slave`` with its table of FMI functions built once per process.

fmpy binds the FMI functions of every instance it creates by inspecting the signatures of its
own Python wrappers (``inspect.signature`` for each of ~40 functions): ~0.7 ms a block (a native
10 s run takes 15 ms in all). The signatures are those of the class, the same for every
instance: :class:`FMU2FastSlave` inspects them for the first instance and gives every later one
the same argument and result types, function by function, from its own library.
"""

from __future__ import annotations

from fmpy.fmi2 import FMU2Slave


class FMU2FastSlave(FMU2Slave):
    """``FMU2Slave`` (same arguments, same behaviour) whose function table is inspected once.
    (fmpy picks the FMI version's function prefix by the class name: it starts with FMU2.)"""

    _signatures: dict | None = None   # FMI function name -> (argnames, argtypes, restype)

    def _loadFunctions(self) -> None:
        signatures = type(self)._signatures
        if signatures is None:
            super()._loadFunctions()
            type(self)._signatures = {name: (f.argnames, f.argtypes, f.restype)
                                      for name, f in self._functions.items()}
            return
        for name, (argnames, argtypes, restype) in signatures.items():
            function = getattr(self.dll, name)  # AttributeError for a missing one, as fmpy's
            function.argnames, function.argtypes, function.restype = argnames, argtypes, restype
            self._functions[name] = function


__all__ = ["FMU2FastSlave"]
