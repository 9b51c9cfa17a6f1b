"""ctypes binding of the C plant core native/plant/arm_core.c, for the equality tests.

:func:`compile_core` builds a shared library from arm_core.c alone (the flags of fmus/native.py:
C99, -Werror, -ffp-contract=off); :class:`CArm` drives one C model with the method names of
:class:`fmus.plant.ArmModel`, and raises the Python core's exceptions (ValueError,
ArmDivergedError) with the C core's message, so that both cores can be run side by side.
"""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

import numpy as np

from fmus.native import CFLAGS
from fmus.plant import DEFAULT_MIN_SUBSTEPS, ArmDivergedError, ArmInitialState, ArmParameters

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "native" / "plant" / "arm_core.c"
#: the shared C the core uses (the repr of floats in its messages)
REPR_SOURCE = ROOT / "native" / "common" / "python_repr.c"
HEADER = SOURCE.with_suffix(".h")

ARM_OK, ARM_INVALID, ARM_DIVERGED, ARM_NO_MEMORY = 0, 1, 2, 3
MESSAGE_SIZE = 1024
N_MEASUREMENTS = 11
STEPPER_SCALARS = 7

_double_p = ctypes.POINTER(ctypes.c_double)
FORCES = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_double, _double_p)


class _Parameters(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in
                ("EI", "arm_length", "I_rho", "J", "M", "rho", "K", "I_h")]


class _Initial(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in
                ("theta_initial", "theta_dot_initial", "gamma_tip_initial", "alpha_tip_initial")]


class _HeldForces(ctypes.Structure):
    _fields_ = [("held", ctypes.c_double * 3), ("paper_disturbances", ctypes.c_int)]


def compile_core(out_dir: Path, extra_flags=()) -> ctypes.CDLL:
    """arm_core.c (with the shared python_repr.c) compiled into ``out_dir``/libarm_core.so (its functions visible),
    loaded, its signatures set."""
    library = Path(out_dir) / "libarm_core.so"
    command = ["gcc", *CFLAGS, "-fvisibility=default", *extra_flags, f"-I{REPR_SOURCE.parent}",
               "-o", str(library), str(SOURCE), str(REPR_SOURCE), "-lm"]
    subprocess.run(command, check=True, capture_output=True, text=True)
    lib = ctypes.CDLL(str(library))
    p, c_size, c_int = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int
    signatures = {
        "arm_paper_parameters": (_Parameters, []),
        "arm_paper_initial_state": (_Initial, []),
        "arm_paper_disturbances": (None, [ctypes.c_double, _double_p]),
        "arm_held_forces": (None, [p, ctypes.c_double, _double_p]),
        "arm_validate_parameters": (c_int, [ctypes.POINTER(_Parameters), ctypes.c_char_p, c_size]),
        "arm_validate_initial_state": (c_int, [ctypes.POINTER(_Initial), ctypes.c_char_p, c_size]),
        "arm_validate_cells": (c_int, [ctypes.c_long, ctypes.c_char_p, c_size]),
        "arm_validate_min_substeps": (c_int, [ctypes.c_long, ctypes.c_char_p, c_size]),
        "arm_create": (c_int, [ctypes.POINTER(_Parameters), ctypes.c_long, ctypes.c_long,
                               ctypes.POINTER(p), ctypes.c_char_p, c_size]),
        "arm_clone": (p, [p]),
        "arm_destroy": (None, [p]),
        "arm_n_cells": (c_int, [p]),
        "arm_min_substeps": (ctypes.c_long, [p]),
        "arm_n_dof": (c_size, [p]),
        "arm_nodes": (_double_p, [p]),
        "arm_mass_diagonal": (_double_p, [p]),
        "arm_omega_max_bound": (ctypes.c_double, [p]),
        "arm_stable_step": (ctypes.c_double, [p]),
        "arm_measurement_vector": (None, [p, _double_p]),
        "arm_profiles": (None, [p, _double_p, _double_p]),
        "arm_kinetic_energy": (ctypes.c_double, [p]),
        "arm_potential_energy": (ctypes.c_double, [p]),
        "arm_energy": (ctypes.c_double, [p]),
        "arm_boundary_power": (ctypes.c_double, [p, _double_p]),
        "arm_energy_balance": (None, [p, _double_p, _double_p]),
        "arm_set_state": (c_int, [p, ctypes.c_double, ctypes.c_double, _double_p, _double_p,
                                  _double_p, _double_p, ctypes.c_char_p, c_size]),
        "arm_set_paper_initial_state": (c_int, [p, ctypes.POINTER(_Initial), ctypes.c_char_p,
                                                c_size]),
        "arm_state_length": (c_size, [p]),
        "arm_get_state_vector": (None, [p, _double_p]),
        "arm_set_state_vector": (c_int, [p, _double_p, c_size, ctypes.c_char_p, c_size]),
        "arm_state_data": (_double_p, [p]),
        "arm_refresh": (None, [p]),
        "arm_acceleration_data": (_double_p, [p]),
        "arm_stepper_data": (_double_p, [p]),
        "arm_check_caches": (c_int, [p, ctypes.c_char_p, c_size]),
        "arm_nodal_profile": (None, [p, c_int, _double_p, _double_p]),
        "arm_advance": (c_int, [p, ctypes.c_double, ctypes.c_double, FORCES, p,
                                ctypes.c_char_p, c_size]),
        "arm_advance_substeps": (c_int, [p, ctypes.c_double, ctypes.c_double, ctypes.c_long,
                                         FORCES, p, ctypes.c_char_p, c_size]),
        "arm_rhs": (None, [p, ctypes.c_double, _double_p, FORCES, p, _double_p]),
        "arm_accel": (None, [p, _double_p, _double_p]),
    }
    for name, (result, arguments) in signatures.items():
        function = getattr(lib, name)
        function.restype, function.argtypes = result, arguments
    # arm_held_forces as an ArmForces pointer, for arm_advance without a Python callback
    lib.held_forces_pointer = FORCES(ctypes.cast(lib.arm_held_forces, ctypes.c_void_p).value)
    return lib


def _pointer(array: np.ndarray):
    return array.ctypes.data_as(_double_p)


def check(status: int, message) -> None:
    """Raise the Python core's exception for a C status (the C message as its text)."""
    text = message.value.decode()
    if status == ARM_INVALID:
        raise ValueError(text)
    if status == ARM_DIVERGED:
        raise ArmDivergedError(text)
    if status != ARM_OK:
        raise MemoryError(text)


def parameters(params: ArmParameters) -> _Parameters:
    return _Parameters(*(getattr(params, name) for name, _ in _Parameters._fields_))


def initial_state(initial: ArmInitialState) -> _Initial:
    return _Initial(*(getattr(initial, name) for name, _ in _Initial._fields_))


class CArm:
    """One C arm model, with ArmModel's methods (the ones the tests compare)."""

    def __init__(self, lib: ctypes.CDLL, params: ArmParameters, n_cells: int,
                 min_substeps: int = DEFAULT_MIN_SUBSTEPS):
        self.lib = lib
        handle = ctypes.c_void_p()
        message = ctypes.create_string_buffer(MESSAGE_SIZE)
        check(lib.arm_create(ctypes.byref(parameters(params)), n_cells, min_substeps,
                             ctypes.byref(handle), message, MESSAGE_SIZE), message)
        self.handle = handle
        self.n_cells = lib.arm_n_cells(handle)
        self.min_substeps = lib.arm_min_substeps(handle)
        self.n_dof = lib.arm_n_dof(handle)
        self.nodes = np.ctypeslib.as_array(lib.arm_nodes(handle), (self.n_cells + 1,)).copy()
        self._message = message

    def __del__(self):
        handle = getattr(self, "handle", None)
        if handle:
            self.lib.arm_destroy(handle)
            self.handle = None

    def clone(self) -> "CArm":
        copy = object.__new__(CArm)
        copy.__dict__.update(self.__dict__)
        copy.handle = ctypes.c_void_p(self.lib.arm_clone(self.handle))
        copy._message = ctypes.create_string_buffer(MESSAGE_SIZE)
        return copy

    def _call(self, function, *arguments) -> None:
        check(function(self.handle, *arguments, self._message, MESSAGE_SIZE), self._message)

    # ------------------------------------------------------------------ as ArmModel
    def stable_step(self) -> float:
        return self.lib.arm_stable_step(self.handle)

    def omega_max_bound(self) -> float:
        return self.lib.arm_omega_max_bound(self.handle)

    def mass_diagonal(self) -> np.ndarray:
        return np.ctypeslib.as_array(self.lib.arm_mass_diagonal(self.handle), (self.n_dof,)).copy()

    def measurement_vector(self, out: np.ndarray) -> None:
        self.lib.arm_measurement_vector(self.handle, _pointer(out))

    def profiles(self) -> tuple[np.ndarray, np.ndarray]:
        gamma, alpha = np.empty(self.n_cells + 1), np.empty(self.n_cells + 1)
        self.lib.arm_profiles(self.handle, _pointer(gamma), _pointer(alpha))
        return gamma, alpha

    def kinetic_energy(self) -> float:
        return self.lib.arm_kinetic_energy(self.handle)

    def potential_energy(self) -> float:
        return self.lib.arm_potential_energy(self.handle)

    def energy(self) -> float:
        return self.lib.arm_energy(self.handle)

    def boundary_power(self, forces_now) -> float:
        return self.lib.arm_boundary_power(self.handle, _pointer(np.array(forces_now, float)))

    def energy_balance(self) -> tuple[float, float]:
        mismatch, scale = ctypes.c_double(), ctypes.c_double()
        self.lib.arm_energy_balance(self.handle, ctypes.byref(mismatch), ctypes.byref(scale))
        return mismatch.value, scale.value

    def set_state(self, theta, theta_dot, gamma, alpha, gamma_dot, alpha_dot) -> None:
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (gamma, alpha, gamma_dot, alpha_dot)]
        self._call(self.lib.arm_set_state, theta, theta_dot, *map(_pointer, arrays))

    def caches(self) -> dict[str, np.ndarray]:
        """Views of the C core's state and stepper caches (written in place by a restore)."""
        lib, handle = self.lib, self.handle
        return {"state": np.ctypeslib.as_array(lib.arm_state_data(handle), (2 * self.n_dof,)),
                "acceleration": np.ctypeslib.as_array(lib.arm_acceleration_data(handle), (self.n_dof,)),
                "stepper": np.ctypeslib.as_array(lib.arm_stepper_data(handle), (STEPPER_SCALARS,))}

    def check_caches(self) -> None:
        self._call(self.lib.arm_check_caches)

    def set_paper_initial_state(self, initial: ArmInitialState = ArmInitialState()) -> None:
        self._call(self.lib.arm_set_paper_initial_state, ctypes.byref(initial_state(initial)))

    def get_state_vector(self) -> np.ndarray:
        y = np.empty(self.lib.arm_state_length(self.handle))
        self.lib.arm_get_state_vector(self.handle, _pointer(y))
        return y

    def set_state_vector(self, y) -> None:
        y = np.ascontiguousarray(y, dtype=float)
        self._call(self.lib.arm_set_state_vector, _pointer(y), y.size)

    def advance(self, t0: float, H: float, forces) -> None:
        """forces: a Python function of t (called back from C), or an ArmHeldForces tuple
        (held, paper_disturbances) evaluated by the C core's arm_held_forces."""
        function, context = self._forces(forces)
        self._call(self.lib.arm_advance, t0, H, function, context)

    def advance_substeps(self, t0: float, H: float, n_substeps: int, forces) -> None:
        function, context = self._forces(forces)
        self._call(self.lib.arm_advance_substeps, t0, H, n_substeps, function, context)

    def rhs(self, t: float, y, forces) -> np.ndarray:
        y = np.ascontiguousarray(y, dtype=float)
        out = np.empty_like(y)
        function, context = self._forces(forces)
        self.lib.arm_rhs(self.handle, t, _pointer(y), function, context, _pointer(out))
        return out

    def accel(self, q) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=float)
        out = np.empty_like(q)
        self.lib.arm_accel(self.handle, _pointer(q), _pointer(out))
        return out

    def _forces(self, forces):
        if isinstance(forces, tuple):
            held, paper = forces
            self._held = _HeldForces((ctypes.c_double * 3)(*held), int(paper))
            return self.lib.held_forces_pointer, ctypes.cast(ctypes.byref(self._held), ctypes.c_void_p)

        def call(_context, t, out):
            out[0], out[1], out[2] = forces(t)
        self._callback = FORCES(call)   # kept alive for the call
        return self._callback, None
