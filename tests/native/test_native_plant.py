"""The C plant core (native/plant/arm_core.c) against the Python core (fmus/plant), through ctypes.

The second implementation is the expectation: both cores step the same inputs (the paper's and
the free run's actuator outputs, hypothesis-drawn parameters, states, forces, n_cells and steps)
and must agree

* bit for bit everywhere: the Python core sums in orders its code pins (no BLAS; the banded
  force for N <= 120, the stencil beyond) and the C core does the same IEEE operations in the
  same order: the discretisation (nodes, masses, the stable step), the paper's disturbances,
  the force, the Verlet trajectory, every measurement, the profiles, the energies, the boundary
  power and the blow-up detector's energy balance;
* with the same errors (type and message) for the same bad cases.
"""

from __future__ import annotations

import math
import re
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from fmus.oracle import run_closed_loop
from fmus.plant import (DEFAULT_CELLS, DEFAULT_MIN_SUBSTEPS, ENERGY_BALANCE_LIMIT, MAX_CELLS,
                        MAX_SUBSTEPS, MEASUREMENT_NAMES, STABILITY_SAFETY, ArmDivergedError,
                        ArmInitialState, ArmModel, ArmParameters, paper_disturbances)
from fmus.plant import discretisation as python_discretisation
from fmus.plant import stepper as python_stepper
from native_arm_core import HEADER, CArm, compile_core

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the C core needs gcc")

RTOL = 1e-12
STEP = 1e-3


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return compile_core(tmp_path_factory.mktemp("arm_core"))


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def relative_difference(a, b, scale=None) -> float:
    """max |a - b| / max |scale| (scale: a, by default)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    reference = np.max(np.abs(a if scale is None else scale))
    return float(np.max(np.abs(a - b)) / reference) if reference > 0 else float(np.max(np.abs(b)))


def outputs(model) -> dict[str, np.ndarray]:
    measurements = np.empty(len(MEASUREMENT_NAMES))
    model.measurement_vector(measurements)
    return {"y": model.get_state_vector(), "m": measurements, "profiles": np.concatenate(model.profiles()),
            "energies": np.array([model.energy(), model.kinetic_energy(), model.potential_energy()]),
            "balance": np.array(model.energy_balance())}


def held_forces(held, disturbances: bool):
    """The plant FMU's force function (fmus/plant/fmu.py) of the held inputs."""
    f1, f2, f3 = held
    if not disturbances:
        return lambda t: (f1, f2, f3)

    def forces(t):
        d1, d2, d3 = paper_disturbances(t)
        return (f1 + d1, f2 + d2, f3 + d3)
    return forces


def replay(models, held_sequence, step, disturbances=True, start=0.0):
    """Step each model over the held inputs (one row per step, t_k = start + k*step), as the
    master does; the outputs after every step, per model."""
    records = [[] for _ in models]
    for k, held in enumerate(held_sequence):
        t = start + k * step
        held = tuple(float(f) for f in held)
        for model, record in zip(models, records):
            if isinstance(model, CArm):
                model.advance(t, start + (k + 1) * step - t, (held, disturbances))
            else:
                model.advance(t, start + (k + 1) * step - t, held_forces(held, disturbances))
            record.append(outputs(model))
    return [{key: np.array([row[key] for row in record]) for key in record[0]} for record in records]


def assert_bit_identical(python: dict, c: dict, keys=None) -> None:
    """Every recorded output (state, measurements, profiles, energies and the energy balance;
    or those of ``keys``) the same bits; np.testing names the first that differs."""
    assert python.keys() == c.keys()
    for key in keys or python:
        np.testing.assert_array_equal(c[key], python[key], err_msg=key, strict=True)
        assert same_bits(python[key], c[key]), key   # the signs of zeros too


# ------------------------------------------------------------------ constants and the discretisation
def test_constants_and_paper_values_are_the_python_cores(lib):
    header = HEADER.read_text()
    defines = dict(re.findall(r"#define (ARM_\w+) ([\d.]+)", header))
    assert {k: float(v) for k, v in defines.items()
            if k not in ("ARM_MESSAGE_SIZE", "ARM_STEPPER_SCALARS")} == {
        "ARM_DEFAULT_CELLS": DEFAULT_CELLS, "ARM_MAX_CELLS": MAX_CELLS,
        "ARM_STABILITY_SAFETY": STABILITY_SAFETY, "ARM_ENERGY_BALANCE_LIMIT": ENERGY_BALANCE_LIMIT,
        "ARM_MAX_SUBSTEPS": MAX_SUBSTEPS, "ARM_DEFAULT_MIN_SUBSTEPS": DEFAULT_MIN_SUBSTEPS,
        "ARM_BALANCE_CHECK_SUBSTEPS": python_stepper._BALANCE_CHECK_SUBSTEPS,
        "ARM_N_MEASUREMENTS": len(MEASUREMENT_NAMES),
        "ARM_BAND_MAX_DOF": python_discretisation._BAND_MAX_DOF}
    paper, initial = lib.arm_paper_parameters(), lib.arm_paper_initial_state()
    assert {name: getattr(paper, name) for name, _ in paper._fields_} == vars(ArmParameters())
    assert {name: getattr(initial, name) for name, _ in initial._fields_} == vars(ArmInitialState())


def test_paper_disturbances_bit_identical(lib):
    times = np.concatenate([np.arange(10001) * STEP, np.random.default_rng(3).uniform(-50, 50, 2000)])
    out = (lib.arm_paper_disturbances.argtypes[1]._type_ * 3)()
    for t in times.tolist():
        lib.arm_paper_disturbances(t, out)
        assert tuple(out) == paper_disturbances(t), t


@pytest.mark.parametrize("n_cells", [2, 3, 7, 40, 120, 121, 333, MAX_CELLS])
def test_discretisation_bit_identical(lib, n_cells):
    """The force at a random q bit for bit (the banded force to N = 120, the stencil beyond),
    and within 1e-12 of the Python core's other formulation of the same force."""
    params = ArmParameters(EI=3.7, arm_length=1.3, I_rho=0.6, J=0.02, M=5.0, rho=1.9, K=11.0, I_h=2.5)
    python, c = ArmModel(params, n_cells), CArm(lib, params, n_cells)
    assert same_bits(python.nodes, c.nodes)
    assert same_bits(python.mass_diagonal(), c.mass_diagonal())
    assert python.stable_step() == c.stable_step() and python.omega_max_bound() == c.omega_max_bound()
    assert same_bits(python.get_state_vector(), c.get_state_vector())   # the paper's initial state
    q = np.random.default_rng(n_cells).standard_normal(python.n_dof)
    force = np.empty(python.n_dof)
    python.discretisation.accel(q, force)
    assert same_bits(force, c.accel(q))
    other = (python.discretisation.accel_stencil if n_cells <= 120 else python.discretisation.accel_banded)
    other(q, force)
    assert relative_difference(force, c.accel(q)) <= RTOL


@pytest.mark.parametrize("n_cells", [2, 3, 40, 250])
def test_outputs_of_random_states(lib, n_cells):
    """Measurements, profiles, energies, power and the energy balance of the same state."""
    rng = np.random.default_rng(n_cells)
    python, c = ArmModel(ArmParameters(), n_cells), CArm(lib, ArmParameters(), n_cells)
    for _ in range(20):
        nodal = rng.standard_normal((4, n_cells + 1)) * rng.uniform(0.01, 10.0, (4, 1))
        nodal[:, 0] = 0.0
        theta, theta_dot = rng.uniform(-4, 4, 2)
        for model in (python, c):
            model.set_state(theta, theta_dot, *nodal)
        assert_bit_identical(outputs(python), outputs(c))
        assert math.isclose(python.discretisation.potential_energy_stencil(python.stepper.q),
                            c.potential_energy(), rel_tol=RTOL)   # the strains' other formulation
        forces = tuple(rng.standard_normal(3))
        assert python.boundary_power(forces) == c.boundary_power(forces)
        y = rng.standard_normal(python.stepper.y.size)
        assert same_bits(python.rhs(0.3, y, held_forces(forces, True)), c.rhs(0.3, y, held_forces(forces, True)))


# ------------------------------------------------------------------ the paper's and the free run's inputs
def _run_inputs(controller: str, stop_time: float) -> np.ndarray:
    """The actuator outputs tau held over each step of the oracle's closed loop (0: free)."""
    record = run_closed_loop(stop_time, STEP, controller=controller)
    taus = np.column_stack([record[f"actuator.{c}"] for c in ("tip_force", "tip_moment", "hub_torque")])
    return taus[:-1] + 0.0   # the plant FMU adds its external disturbance inputs (0)


@pytest.mark.parametrize("stop_time", [1.0, pytest.param(10.0, marks=pytest.mark.slow)])
@pytest.mark.parametrize("run", ["adaptive", "none"])
def test_paper_and_free_run_inputs(lib, run, stop_time):
    held = _run_inputs(run, stop_time)
    params = ArmParameters()
    python, c = ArmModel(params, DEFAULT_CELLS), CArm(lib, params, DEFAULT_CELLS)
    assert_bit_identical(*replay([python, c], held, STEP))


@pytest.mark.parametrize("n_cells, min_substeps", [(40, 2), (40, 3), (40, 8), (400, 3)])
def test_min_substeps_bit_identical(lib, n_cells, min_substeps):
    """The paper's inputs with at least min_substeps substeps per 1 ms step (at N = 400 the
    stability rule alone takes 2)."""
    held = _run_inputs("adaptive", 0.1)
    params = ArmParameters()
    python = ArmModel(params, n_cells, min_substeps)
    c = CArm(lib, params, n_cells, min_substeps)
    assert c.min_substeps == python.min_substeps == min_substeps
    assert_bit_identical(*replay([python, c], held, STEP))


# ------------------------------------------------------------------ property-based
def _factor():
    return st.floats(0.05, 20.0)


@st.composite
def cases(draw):
    paper = vars(ArmParameters())
    params = ArmParameters(**{name: value * draw(_factor()) for name, value in paper.items()})
    n_cells = draw(st.one_of(st.integers(2, 160), st.integers(161, MAX_CELLS)))
    # the paper's shape of initial state, or any nodal state (drawn through a seed)
    initial = draw(st.one_of(st.builds(ArmInitialState, *(st.floats(-2.0, 2.0) for _ in range(4))),
                             st.integers(0, 2 ** 32 - 1)))
    n_steps = draw(st.integers(1, 12))
    forces = draw(st.lists(st.tuples(*(st.floats(-50.0, 50.0) for _ in range(3))),
                           min_size=n_steps, max_size=n_steps))
    substeps = draw(st.floats(0.01, 3.0))   # communication step in stable steps
    min_substeps = draw(st.integers(1, 5))
    return (params, n_cells, min_substeps, initial, forces, substeps, draw(st.booleans()),
            draw(st.floats(-5.0, 5.0)))


@settings(max_examples=80, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_random_parameters_states_forces_and_steps(lib, case):
    params, n_cells, min_substeps, initial, forces, substeps, disturbances, start = case
    models = [ArmModel(params, n_cells, min_substeps), CArm(lib, params, n_cells, min_substeps)]
    if isinstance(initial, int):
        rng = np.random.default_rng(initial)
        theta, theta_dot = rng.uniform(-2.0, 2.0, 2)
        nodal = rng.standard_normal((4, n_cells + 1)) * rng.uniform(0.0, 2.0, (4, 1))
        nodal[:, 0] = 0.0
    for model in models:
        if isinstance(initial, int):
            model.set_state(theta, theta_dot, *nodal)
        else:
            model.set_paper_initial_state(initial)
    step = substeps * models[0].stable_step()
    assert_bit_identical(*replay(models, forces, step, disturbances, start))


# ------------------------------------------------------------------ state
def test_clone_and_state_vector_continue_bit_identically(lib):
    held = _run_inputs("adaptive", 0.2)
    c = CArm(lib, ArmParameters(), 200)
    replay([c], held[:100], STEP)
    y = c.get_state_vector()
    twin = c.clone()
    restored = CArm(lib, ArmParameters(), 200)
    restored.set_state_vector(y)
    ahead = [replay([model], held[100:], STEP, start=0.1)[0] for model in (c, twin, restored)]
    python = ArmModel(ArmParameters(), 200)
    python.set_state_vector(y)
    reference = replay([python], held[100:], STEP, start=0.1)[0]
    going_on, cloned, restored_record = ahead
    assert_bit_identical(reference, restored_record)
    assert_bit_identical(going_on, cloned)
    # c and its clone keep the energy balance since their start; a restored core starts anew
    assert_bit_identical(reference, going_on, keys=("y", "m", "profiles", "energies"))


def test_saved_caches_restore_the_whole_core(lib):
    """State, acceleration and stepper written into a fresh core (as a deserialized FMU state)
    continue bit-identically, the blow-up detector's balance included; a cache that is not the
    state's is refused, naming it."""
    held = _run_inputs("adaptive", 0.2)
    c = CArm(lib, ArmParameters(), 40)
    replay([c], held[:77], STEP)
    saved = {name: array.copy() for name, array in c.caches().items()}
    restored = CArm(lib, ArmParameters(), 40)
    for name, array in restored.caches().items():
        array[:] = saved[name]
    restored.check_caches()
    ahead = [replay([model], held[77:], STEP, start=0.077)[0] for model in (c, restored)]
    assert_bit_identical(*ahead)
    assert same_bits(c.energy_balance(), restored.energy_balance())
    for name, index, value, says in [("acceleration", 3, 1.0, "acceleration[3] = "),
                                     ("stepper", 1, 0.5, "stepper v[N] = 0.5"),
                                     ("stepper", 4, math.inf, "boundary work W = inf"),
                                     ("stepper", 6, 2.5, "substeps since the balance check = 2.5"),
                                     ("stepper", 6, 32.0, "must be a whole number in [0, 32)")]:
        caches = restored.caches()
        kept = caches[name][index]
        caches[name][index] = value
        with pytest.raises(ValueError, match=re.escape(says)):
            restored.check_caches()
        caches[name][index] = kept
    restored.check_caches()


# ------------------------------------------------------------------ the same errors
def _error(call):
    try:
        call()
    except (ValueError, ArmDivergedError) as error:
        return type(error), str(error)
    return None


def assert_same_error(python_call, c_call):
    expected = _error(python_call)
    assert expected is not None
    assert _error(c_call) == expected


# -7.120236347223045e-307: a power of two's neighbour, whose repr is not %.16e's shortest
# round trip (17 digits there: the message must still read as Python's)
BAD_NUMBERS = [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.5, -1e-300, -7.120236347223045e-307]


@pytest.mark.parametrize("name", list(vars(ArmParameters())))
@pytest.mark.parametrize("value", BAD_NUMBERS)
def test_bad_parameters(lib, name, value):
    params = ArmParameters(**{**vars(ArmParameters()), name: value})
    assert_same_error(lambda: ArmModel(params), lambda: CArm(lib, params, DEFAULT_CELLS))


@pytest.mark.parametrize("n_cells", [-3, 0, 1, MAX_CELLS + 1, 10 ** 6])
def test_bad_cells(lib, n_cells):
    assert_same_error(lambda: ArmModel(ArmParameters(), n_cells),
                      lambda: CArm(lib, ArmParameters(), n_cells))


@pytest.mark.parametrize("min_substeps", [0, -3, MAX_SUBSTEPS + 1, 10 ** 6])
def test_bad_min_substeps(lib, min_substeps):
    assert_same_error(lambda: ArmModel(ArmParameters(), 40, min_substeps),
                      lambda: CArm(lib, ArmParameters(), 40, min_substeps))


@pytest.fixture
def pair(lib):
    return ArmModel(ArmParameters(), 40), CArm(lib, ArmParameters(), 40)


@pytest.mark.parametrize("name", list(vars(ArmInitialState())))
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_bad_initial_state(pair, name, value):
    initial = ArmInitialState(**{**vars(ArmInitialState()), name: value})
    python, c = pair
    assert_same_error(lambda: python.set_paper_initial_state(initial),
                      lambda: c.set_paper_initial_state(initial))


@pytest.mark.parametrize("case", ["theta", "theta_dot", "clamp", "nan_in_alpha", "inf_in_alpha_dot"])
def test_bad_set_state(pair, case):
    nodal = np.zeros((4, 41))
    theta, theta_dot = 0.1, 0.0
    if case == "theta":
        theta = math.nan
    elif case == "theta_dot":
        theta_dot = -math.inf
    elif case == "clamp":
        nodal[0, 0] = 1e-7
    elif case == "nan_in_alpha":
        nodal[1, 7] = math.nan
    else:
        nodal[3, 40] = math.inf
    python, c = pair
    assert_same_error(lambda: python.set_state(theta, theta_dot, *nodal),
                      lambda: c.set_state(theta, theta_dot, *nodal))


@pytest.mark.parametrize("y", [np.zeros(161), np.zeros(163), np.full(162, math.nan)], ids=["short", "long", "nan"])
def test_bad_state_vector(pair, y):
    python, c = pair
    assert_same_error(lambda: python.set_state_vector(y), lambda: c.set_state_vector(y))


@pytest.mark.parametrize("t0, H", [(math.nan, STEP), (math.inf, STEP), (0.0, -STEP), (0.0, math.nan),
                                   (0.0, math.inf), (0.0, 1e3), (0.0, 1e300), (0.0, 1.7e308)])
def test_bad_steps(pair, t0, H):
    python, c = pair
    assert_same_error(lambda: python.advance(t0, H, held_forces((0, 0, 0), True)),
                      lambda: c.advance(t0, H, ((0.0, 0.0, 0.0), True)))


def test_a_subnormal_step_takes_one_substep_alike(lib):
    """H / stable step rounds to 0 (a soft arm): both cores take one substep (the Python core
    divided by zero, the C core refused n_substeps = 0)."""
    soft = ArmParameters(EI=1e-6, K=1e-6)
    python, c = ArmModel(soft, 2), CArm(lib, soft, 2)
    assert 5e-324 / python.stable_step() == 0.0
    python.advance(0.0, 5e-324, held_forces((0.3, 0.0, 0.0), True))
    c.advance(0.0, 5e-324, ((0.3, 0.0, 0.0), True))
    assert_bit_identical(outputs(python), outputs(c))


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("forces", [(math.nan, 0.0, 0.0), (0.0, 0.0, math.inf)])
def test_non_finite_forces_diverge(pair, forces):
    python, c = pair
    assert_same_error(lambda: python.advance(0.25, STEP, held_forces(forces, True)),
                      lambda: c.advance(0.25, STEP, (forces, True)))


@pytest.mark.parametrize("over", [1.01, 1.5, 3.0])
def test_unstable_substeps_blow_up_alike(pair, over):
    """Above the stability limit both detectors fire at the same step with the same message."""
    python, c = pair
    dt = over * python.stable_step() / STABILITY_SAFETY
    for k in range(200):
        t0 = k * 4 * dt
        expected = _error(lambda: python.advance_substeps(t0, 4 * dt, 4, held_forces((0.1, 0, 0), True)))
        got = _error(lambda: c.advance_substeps(t0, 4 * dt, 4, ((0.1, 0.0, 0.0), True)))
        assert got == expected, k
        if expected is not None:
            break
    assert expected is not None and expected[0] is ArmDivergedError
