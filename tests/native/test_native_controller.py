"""The C controller core native/controller/ftc_core.c against its Python twin fmus/controller.

A test library compiled from ftc_core.c alone (no FMI) is driven through ctypes beside the
Python laws: over the paper's and the baseline's closed-loop runs (the oracle's loop, every
communication point compared) and over hypothesis-drawn gains, design values, measurements,
times and steps in every derivative mode. Both sides use the same IEEE operations in the same
order, so every number must be BIT-identical (commands, varpi, the whole state after each
step); a bad argument must give the same error text as the Python ValueError, and leave both
unchanged. Floats in those messages are Python's repr, which native/common/python_repr.c
mirrors (tested against repr itself).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import struct
import subprocess
from dataclasses import asdict, fields
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from fmus import oracle
from fmus.controller import AdaptiveFTCLaw, BaselineLaw, ControllerGains, DesignModel
from fmus.controller.parameters import (QHAT_BOUND_INITIAL_DEFAULT, QHAT_INITIAL_DEFAULT,
                                        THETA_D_DEFAULT)
from fmus.native import CFLAGS

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "native" / "controller" / "ftc_core.c"
REPR = ROOT / "native" / "common" / "python_repr.c"  # the repr of floats in the messages
MESSAGE_SIZE = 1024                      # FTC_MESSAGE_SIZE
KINDS = {"adaptive": 0, "baseline": 1}   # FtcKind
PYTHON_LAWS = {"adaptive": AdaptiveFTCLaw, "baseline": BaselineLaw}
GAIN_SCALARS = ("k", "k1", "k2", "k3", "k4")
GAIN_TRIPLES = ("phi", "varphi", "varrho")
DESIGN_NAMES = tuple(f.name for f in fields(DesignModel))

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the C core needs gcc")

Triple = ctypes.c_double * 3
Vector = ctypes.c_double * 11


class Gains(ctypes.Structure):
    _fields_ = [*((name, ctypes.c_double) for name in GAIN_SCALARS),
                *((name, Triple) for name in GAIN_TRIPLES)]


class Design(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in DESIGN_NAMES]


def _declare(lib) -> None:
    d, p, i, z = ctypes.c_double, ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t
    signatures = {
        "ftc_law_size": (z, []),
        "ftc_law_init": (i, [p, i, p, p, d, p, p, i, p]),
        "ftc_evaluate": (i, [p, d, p, p, p, p]),
        "ftc_do_step": (i, [p, d, d, p, p]),
        "ftc_substep_count": (i, [p, d, ctypes.POINTER(ctypes.c_long), p]),
        "ftc_state_size": (z, [p]),
        "ftc_get_state": (None, [p, p]),
        "ftc_set_state": (i, [p, p, z, p]),
        "ftc_estimates": (None, [p, p, p]),
        "ftc_gains_default": (None, [p]),
        "ftc_design_default": (None, [p]),
        "ftc_theta_d_default": (d, []),
        "ftc_initial_estimates_default": (None, [p, p]),
        "ftc_sliding_variables": (None, [p, d, p]),
        "ftc_model_based_terms": (None, [p, d, p, p, p, p]),
        "ftc_auxiliary_function": (d, [d, d, d, d]),
        "ftc_adaptive_law_rates": (None, [d] * 8 + [p, p]),
        "ftc_sgn": (d, [d]),
        "ftc_estimator_estimate": (i, [p, i, d, p, p, p]),
        "ftc_estimator_commit": (i, [p, i, d, p, p]),
        "python_repr": (ctypes.c_char_p, [d, p]),
    }
    for name, (restype, argtypes) in signatures.items():
        function = getattr(lib, name)
        function.restype, function.argtypes = restype, argtypes


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    """ftc_core.c (with the shared python_repr.c), compiled with the native build's flags (its symbols visible: the FMUs
    export only the fmi2 functions)."""
    library = tmp_path_factory.mktemp("ftc_core") / "libftc_core.so"
    subprocess.run(["gcc", *CFLAGS, "-fvisibility=default", f"-I{REPR.parent}", "-o",
                    str(library), str(CORE), str(REPR), "-lm"],
                   check=True, capture_output=True)
    handle = ctypes.CDLL(str(library))
    _declare(handle)
    return handle


class CoreError(ValueError):
    """FTC_ERROR from the C core, with its message."""


def bits(values) -> bytes:
    """The IEEE bit patterns of ``values`` (bit-identical, -0.0 and NaN included)."""
    values = list(values)
    return struct.pack(f"<{len(values)}d", *values)


def c_gains(values: dict) -> Gains:
    return Gains(*(values[n] for n in GAIN_SCALARS), *(Triple(*values[n]) for n in GAIN_TRIPLES))


def c_design(values: dict) -> Design:
    return Design(*(values[n] for n in DESIGN_NAMES))


class CLaw:
    """The C law through ctypes, with the Python law's methods."""

    def __init__(self, lib, kind, gains: dict, design: dict, theta_d=THETA_D_DEFAULT,
                 qhat_initial=QHAT_INITIAL_DEFAULT, Qhat_initial=QHAT_BOUND_INITIAL_DEFAULT,
                 derivative_mode=0):
        self.kind = kind
        self._lib = lib
        self._law = (ctypes.c_double * (lib.ftc_law_size() // 8 + 1))()
        self._message = ctypes.create_string_buffer(MESSAGE_SIZE)
        self._check(lib.ftc_law_init(self._law, KINDS[kind], ctypes.byref(c_gains(gains)),
                                     ctypes.byref(c_design(design)), theta_d,
                                     Triple(*qhat_initial), Triple(*Qhat_initial),
                                     derivative_mode, self._message))

    def _check(self, status: int) -> None:
        if status != 0:
            raise CoreError(self._message.value.decode())

    def evaluate(self, t, measurements):
        commands, varpi = Triple(), Triple()
        self._check(self._lib.ftc_evaluate(self._law, t, Vector(*measurements), commands, varpi,
                                           self._message))
        return list(commands), list(varpi)

    def do_step(self, t, H, measurements):
        self._check(self._lib.ftc_do_step(self._law, t, H, Vector(*measurements), self._message))

    def substep_count(self, H):
        n = ctypes.c_long()
        self._check(self._lib.ftc_substep_count(self._law, H, ctypes.byref(n), self._message))
        return n.value

    def state_size(self):
        return self._lib.ftc_state_size(self._law)

    def get_state(self):
        state = (ctypes.c_double * max(1, self.state_size()))()
        self._lib.ftc_get_state(self._law, state)
        return list(state)[: self.state_size()]

    def set_state(self, s):
        s = list(s)
        self._check(self._lib.ftc_set_state(self._law, (ctypes.c_double * max(1, len(s)))(*s),
                                            len(s), self._message))

    @property
    def qhat(self):
        qhat, Qhat = Triple(), Triple()
        self._lib.ftc_estimates(self._law, qhat, Qhat)
        return list(qhat)

    @property
    def Qhat(self):
        qhat, Qhat = Triple(), Triple()
        self._lib.ftc_estimates(self._law, qhat, Qhat)
        return list(Qhat)


def _floats(result) -> list[float]:
    """The floats in a result (None, a float, nested lists and tuples of them), in order."""
    if result is None:
        return []
    if isinstance(result, (list, tuple)):
        return [x for item in result for x in _floats(item)]
    return [result]


def outcome(call):
    """('ok', the bits of call()'s floats), or ('error', its ValueError message)."""
    try:
        return ("ok", bits(_floats(call())))
    except ValueError as error:
        return ("error", str(error))


def construct(call):
    """call()'s result, or ('error', its ValueError message)."""
    try:
        return call()
    except ValueError as error:
        return ("error", str(error))


def make_both(lib, kind, gains: dict, design: dict, theta_d=THETA_D_DEFAULT,
              qhat_initial=QHAT_INITIAL_DEFAULT, Qhat_initial=QHAT_BOUND_INITIAL_DEFAULT,
              derivative_mode=0):
    """(Python law, C law) of the same arguments, or their (equal) error messages."""
    extra = dict(qhat_initial=qhat_initial, Qhat_initial=Qhat_initial) if kind == "adaptive" else {}
    py = construct(lambda: PYTHON_LAWS[kind](ControllerGains(**gains), DesignModel(**design),
                                           theta_d=theta_d, derivative_mode=derivative_mode,
                                           **extra))
    c = construct(lambda: CLaw(lib, kind, gains, design, theta_d, qhat_initial, Qhat_initial,
                             derivative_mode))
    return py, c


PAPER_GAINS = asdict(ControllerGains())
PAPER_DESIGN = asdict(DesignModel())
MODES = (0, 1, 2)


# ------------------------------------------------------------------ the message floats
@given(st.floats(allow_nan=True, allow_infinity=True))
@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
def test_format_real_is_python_repr(lib, x):
    text = ctypes.create_string_buffer(40)
    assert lib.python_repr(x, text).decode() == repr(x)


@pytest.mark.parametrize("x", [0.0, -0.0, 1.0, -2.5, 0.1, 1 / 3, 1e-4, 1e-5, 9.999e-5, 1e15,
                               1e16, 1.5e16, 123456789012345678.0, 5e-324, 2.2250738585072014e-308,
                               1.7976931348623157e308, 100000.0, math.pi / 3])
def test_format_real_edges(lib, x):
    text = ctypes.create_string_buffer(40)
    assert lib.python_repr(x, text).decode() == repr(x)


def test_format_real_powers_of_two_and_neighbours(lib):
    """Where the rounding interval is lopsided (a power of two: wider above than below), and
    the doubles next to each, over the whole exponent range."""
    text = ctypes.create_string_buffer(40)
    for k in range(-1074, 1024):
        x = math.ldexp(1.0, k)
        for y in (x, math.nextafter(x, 0.0), math.nextafter(x, math.inf), -x):
            assert lib.python_repr(y, text).decode() == repr(y)


# ------------------------------------------------------------------ parameters
def test_defaults_are_the_python_ones(lib):
    gains, design, qhat, Qhat = Gains(), Design(), Triple(), Triple()
    lib.ftc_gains_default(ctypes.byref(gains))
    lib.ftc_design_default(ctypes.byref(design))
    lib.ftc_initial_estimates_default(qhat, Qhat)
    assert {n: getattr(gains, n) for n in GAIN_SCALARS} == {n: PAPER_GAINS[n] for n in GAIN_SCALARS}
    assert {n: tuple(getattr(gains, n)) for n in GAIN_TRIPLES} == \
        {n: PAPER_GAINS[n] for n in GAIN_TRIPLES}
    assert {n: getattr(design, n) for n in DESIGN_NAMES} == PAPER_DESIGN
    assert bits([lib.ftc_theta_d_default()]) == bits([THETA_D_DEFAULT])
    assert (tuple(qhat), tuple(Qhat)) == (QHAT_INITIAL_DEFAULT, QHAT_BOUND_INITIAL_DEFAULT)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("mode", MODES)
def test_state_sizes(lib, kind, mode):
    """README: adaptive 6 / 13 / 19, baseline 0 / 7 / 13 floats."""
    py, c = make_both(lib, kind, PAPER_GAINS, PAPER_DESIGN, derivative_mode=mode)
    expected = {"adaptive": (6, 13, 19), "baseline": (0, 7, 13)}[kind][mode]
    assert c.state_size() == py.state_size() == expected
    assert bits(c.get_state()) == bits(py.get_state())


# ------------------------------------------------------------------ the paper's runs
class TwinLaw:
    """Drives the oracle's loop with the Python law and compares the C law at every call."""

    def __init__(self, lib, kind, mode, gains, design, theta_d):
        gains, design = asdict(gains or ControllerGains()), asdict(design or DesignModel())
        self.py, self.c = make_both(lib, kind, gains, design, theta_d, derivative_mode=mode)
        self.calls = 0
        self.differing = []       # (call, what, python, c) of every bitwise difference

    def _compare(self, what, py, c):
        self.calls += 1
        if bits(py) != bits(c):
            self.differing.append((self.calls, what, py, c))

    def evaluate(self, t, m):
        commands, varpi = self.py.evaluate(t, m)
        c_commands, c_varpi = self.c.evaluate(t, m)
        self._compare(f"evaluate at t = {t}", commands + varpi, c_commands + c_varpi)
        return commands, varpi

    def do_step(self, t, H, m):
        self.py.do_step(t, H, m)
        self.c.do_step(t, H, m)
        self._compare(f"state after the step from t = {t}", self.py.get_state(), self.c.get_state())


def _twin_run(lib, monkeypatch, kind, mode, stop_time):
    twins = []

    def law_class(gains=None, design=None, theta_d=THETA_D_DEFAULT):
        twins.append(TwinLaw(lib, kind, mode, gains, design, theta_d))
        return twins[-1]

    monkeypatch.setattr(oracle, "AdaptiveFTCLaw" if kind == "adaptive" else "BaselineLaw",
                        law_class)
    oracle.run_closed_loop(stop_time=stop_time, controller=kind, record_every=1000)
    (twin,) = twins
    return twin


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("mode", [0, 1, 2])
def test_paper_runs_bit_identical(lib, monkeypatch, kind, mode):
    """The paper's (adaptive) and the baseline's 10 s closed loop at 1 ms, driven by the Python
    law: the C law's commands, varpi and state are bit-identical at each of the 10001
    communication points and after each of the 10000 steps."""
    twin = _twin_run(lib, monkeypatch, kind, mode, stop_time=10.0)
    assert twin.calls == 10001 + 10000
    assert twin.differing == []
    if kind == "adaptive":   # the run exercised the adaptive law: qhat_3 rose after the fault
        assert twin.c.qhat[2] > 1.2


# ------------------------------------------------------------------ random parameters and inputs
reals = st.floats(-1e3, 1e3, allow_nan=False)
gain_values = st.floats(0.0, 1e3)
leakages = st.floats(0.0, 20.0)
design_values = st.floats(1e-3, 1e3)
measurement = st.one_of(st.just(0.0), st.just(-0.0), st.floats(-50.0, 50.0))


@st.composite
def parameter_sets(draw):
    gains = {n: draw(gain_values) for n in GAIN_SCALARS}
    gains.update({n: tuple(draw(leakages if n != "varrho" else st.floats(0.0, 10.0))
                           for _ in range(3)) for n in GAIN_TRIPLES})
    design = {n: draw(design_values) for n in DESIGN_NAMES}
    return dict(kind=draw(st.sampled_from(list(KINDS))), gains=gains, design=design,
                theta_d=draw(st.floats(-4.0, 4.0)),
                qhat_initial=tuple(draw(st.floats(-10.0, 10.0)) for _ in range(3)),
                Qhat_initial=tuple(draw(st.floats(-10.0, 10.0)) for _ in range(3)),
                derivative_mode=draw(st.sampled_from(MODES)))


steps = st.lists(st.tuples(st.floats(1e-5, 0.2), st.lists(measurement, min_size=11, max_size=11),
                           st.booleans()), min_size=1, max_size=12)


@given(parameters=parameter_sets(), start=st.floats(-10.0, 10.0), sequence=steps)
@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
def test_random_runs_bit_identical(lib, parameters, start, sequence):
    """Any valid parameters, measurements, times and steps: the same commands, varpi and state,
    bit for bit, also through a rollback (set_state of the state before the step, then the
    step again)."""
    py, c = make_both(lib, **parameters)
    t = start
    for H, m, roll_back in sequence:
        assert bits(sum(c.evaluate(t, m), [])) == bits(sum(py.evaluate(t, m), []))
        before = py.get_state()
        py.do_step(t, H, m)
        c.do_step(t, H, m)
        assert bits(c.get_state()) == bits(py.get_state())
        if roll_back:
            c.set_state(before)
            py.set_state(before)
            c.do_step(t, H, m)
            py.do_step(t, H, m)
            assert bits(c.get_state()) == bits(py.get_state())
        t = t + H
    assert bits(c.qhat + c.Qhat) == bits(py.qhat + py.Qhat if parameters["kind"] == "adaptive"
                                         else [0.0] * 6)


@given(H=st.one_of(st.floats(1e-6, 1e3), st.sampled_from([0.5, 0.25, 1.0, 2.0, 10.0])),
       rate=st.one_of(st.floats(0.0, 1e3), st.sampled_from([0.0, 0.4, 0.2, 1.0, 0.1])),
       channel=st.integers(0, 5))
@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
def test_substep_count_same(lib, H, rate, channel):
    """max(1, ceil(H max(phi, varphi) / 0.1)), exact-integer quotients included (H = 0.5,
    phi = 0.4: 2 sub-steps), and the same refusal beyond MAX_SUBSTEPS."""
    leakage = [0.0] * 6
    leakage[channel] = rate
    gains = dict(PAPER_GAINS, phi=tuple(leakage[:3]), varphi=tuple(leakage[3:]))
    py, c = make_both(lib, "adaptive", gains, PAPER_DESIGN)
    assert construct(lambda: c.substep_count(H)) == construct(lambda: py.substep_count(H))
    if H == 0.5 and rate == 0.4:
        assert c.substep_count(H) == 2


@given(m=st.lists(st.floats(-1e6, 1e6), min_size=11, max_size=11), theta_d=st.floats(-4, 4),
       parameters=parameter_sets(), q=st.floats(-1e3, 1e3), Q=st.floats(-1e3, 1e3))
@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
def test_shared_formulas_bit_identical(lib, m, theta_d, parameters, q, Q):
    """Function by function: sliding_variables, model_based_terms, auxiliary_function,
    adaptive_law_rates, sgn."""
    from fmus.controller import laws

    gains, design = ControllerGains(**parameters["gains"]), DesignModel(**parameters["design"])
    varpi = Triple()
    lib.ftc_sliding_variables(Vector(*m), theta_d, varpi)
    expected_varpi = laws.sliding_variables(m, theta_d)
    assert bits(varpi) == bits(expected_varpi)
    bracket = Triple()
    lib.ftc_model_based_terms(Vector(*m), theta_d, varpi, ctypes.byref(c_gains(parameters["gains"])),
                              ctypes.byref(c_design(parameters["design"])), bracket)
    expected_bracket = laws.model_based_terms(m, theta_d, expected_varpi, gains, design)
    assert bits(bracket) == bits(expected_bracket)
    for i in range(3):
        th = math.tanh(varpi[i])
        assert bits([lib.ftc_auxiliary_function(bracket[i], th, Q, design.omega)]) == \
            bits([laws.auxiliary_function(bracket[i], th, Q, design.omega)])
        dq, dQ = ctypes.c_double(), ctypes.c_double()
        lib.ftc_adaptive_law_rates(q, Q, varpi[i], th, bracket[i], design.omega, gains.phi[i],
                                   gains.varphi[i], ctypes.byref(dq), ctypes.byref(dQ))
        assert bits([dq.value, dQ.value]) == bits(laws.adaptive_law_rates(
            q, Q, varpi[i], th, bracket[i], design.omega, gains.phi[i], gains.varphi[i]))
        assert bits([lib.ftc_sgn(varpi[i])]) == bits([laws._sgn(varpi[i])])


@given(order=st.sampled_from((1, 2)), start=st.floats(-5.0, 5.0),
       samples=st.lists(st.tuples(st.floats(1e-6, 1.0), st.lists(st.floats(-1e3, 1e3),
                                                                  min_size=5, max_size=5)),
                        min_size=1, max_size=6))
@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
def test_estimator_bit_identical(lib, order, start, samples):
    """BackwardDifferenceEstimator: estimate before each commit, non-uniform steps."""
    from fmus.controller import BackwardDifferenceEstimator

    estimator = BackwardDifferenceEstimator(order, 5)
    held = (ctypes.c_double * 13)()
    message = ctypes.create_string_buffer(MESSAGE_SIZE)
    t = start
    for h, values in samples:
        rates = (ctypes.c_double * 5)()
        assert lib.ftc_estimator_estimate(held, order, t, (ctypes.c_double * 5)(*values), rates,
                                          message) == 0
        assert bits(rates) == bits(estimator.estimate(t, values))
        assert lib.ftc_estimator_commit(held, order, t, (ctypes.c_double * 5)(*values),
                                        message) == 0
        estimator.commit(t, values)
        assert bits(list(held)[: estimator.state_size()]) == bits(estimator.get_state())
        t = t + h


# ------------------------------------------------------------------ the same errors
BAD_VALUES = (math.nan, math.inf, -math.inf, -1.0, 0.0, -0.0, -5e-324)


def _bad_parameter_cases():
    for name in GAIN_SCALARS + GAIN_TRIPLES + DESIGN_NAMES + ("theta_d", "qhat_initial",
                                                              "Qhat_initial"):
        for value in BAD_VALUES:
            yield name, value


def _with(name, value, channel=1):
    """Paper parameters with ``name`` (its channel ``channel`` for triples) set to ``value``."""
    gains, design = dict(PAPER_GAINS), dict(PAPER_DESIGN)
    extra = dict(theta_d=THETA_D_DEFAULT, qhat_initial=QHAT_INITIAL_DEFAULT,
                 Qhat_initial=QHAT_BOUND_INITIAL_DEFAULT)
    for table in (gains, design, extra):
        if name in table:
            if isinstance(table[name], tuple):
                entries = list(table[name])
                entries[channel] = value
                value = tuple(entries)
            table[name] = value
    return gains, design, extra


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name, value", list(_bad_parameter_cases()))
def test_bad_parameters_same_error(lib, kind, name, value):
    """Each parameter at NaN, +-inf, negative, zero: refused by both with the same message
    (or accepted by both: zero gains, theta_d, the initial estimates may be any finite value;
    the baseline ignores the initial estimates)."""
    gains, design, extra = _with(name, value)
    py, c = make_both(lib, kind, gains, design, **extra)
    if isinstance(py, tuple):
        assert c == py
    else:
        assert isinstance(c, CLaw), c
        assert bits(c.get_state()) == bits(py.get_state())


@given(name=st.sampled_from(GAIN_SCALARS + GAIN_TRIPLES + DESIGN_NAMES + ("theta_d",)),
       channel=st.integers(0, 2), value=st.floats(), kind=st.sampled_from(list(KINDS)))
@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
def test_any_parameter_value_same_outcome(lib, name, channel, value, kind):
    gains, design, extra = _with(name, value, channel)
    py, c = make_both(lib, kind, gains, design, **extra)
    if isinstance(py, tuple):
        assert c == py
    else:
        assert isinstance(c, CLaw), c


@pytest.mark.parametrize("mode", MODES)
def test_bad_derivative_mode_same_error(lib, mode):
    for bad in (mode - 3, mode + 3):
        for kind in KINDS:
            py, c = make_both(lib, kind, PAPER_GAINS, PAPER_DESIGN, derivative_mode=bad)
            assert py[0] == "error" and c == py


PAPER_M = [1.0, 0.1, 0.01, 0.02, -0.03, 0.04, 0.05, -0.06, 0.07, 0.08, 0.09]


def _bad_calls():
    """(label, derivative modes, kinds, call(law)) of calls both laws must refuse alike."""
    def with_entry(i, value):
        m = list(PAPER_M)
        m[i] = value
        return m

    for t in (math.nan, math.inf, -math.inf):
        yield f"evaluate t={t}", lambda law, t=t: law.evaluate(t, PAPER_M)
        yield f"do_step t={t}", lambda law, t=t: law.do_step(t, 1e-3, PAPER_M)
    for i in range(11):
        for value in (math.nan, math.inf):
            yield (f"evaluate m[{i}]={value}",
                   lambda law, i=i, value=value: law.evaluate(0.0, with_entry(i, value)))
            yield (f"do_step m[{i}]={value}",
                   lambda law, i=i, value=value: law.do_step(0.0, 1e-3, with_entry(i, value)))
    yield "overflowing sum", lambda law: law.evaluate(0.0, [1e308] * 11)
    for H in (0.0, -0.0, -1e-3, math.nan, math.inf, -math.inf, 5e-324):
        yield f"do_step H={H}", lambda law, H=H: law.do_step(0.0, H, PAPER_M)
    for H in (1e10, 1e300):   # too many RK4 sub-steps at phi = 1 (or accepted by the baseline)
        yield f"do_step H={H}", lambda law, H=H: law.do_step(0.0, H, PAPER_M)
    yield "do_step after a bad evaluate", lambda law: (outcome(lambda: law.evaluate(
        math.nan, PAPER_M)), law.do_step(0.0, 1e-3, PAPER_M))[1]
    # modes 1/2: a time not later than the held sample
    for t in (0.0, -1.0, 1e-3 - 1e-19):
        yield (f"step, then evaluate at t={t}",
               lambda law, t=t: (law.do_step(1e-3, 1e-3, PAPER_M), law.evaluate(t, PAPER_M)))
        yield (f"step, then step at t={t}",
               lambda law, t=t: (law.do_step(1e-3, 1e-3, PAPER_M), law.do_step(t, 1e-3, PAPER_M)))
    # set_state
    yield "set_state too short", lambda law: law.set_state(law.get_state()[:-1])
    yield "set_state too long", lambda law: law.set_state(law.get_state() + [0.0])
    for i in range(6):
        for value in (math.nan, -math.inf):
            def bad_adaptive(law, i=i, value=value):
                s = law.get_state()
                if adaptive_part(law):
                    s[i] = value
                return law.set_state(s)
            yield f"set_state state[{i}]={value}", bad_adaptive
    for count in (math.nan, math.inf, 3.0, 2.0, 1.5, -1.0, -0.0, 1.0):
        yield f"set_state count={count}", lambda law, count=count: _set_held(law, {0: count})
    # held samples: (entry of the estimator's state, value) with the count 2
    for entry, value in ((1, math.nan), (1, math.inf), (3, math.nan), (7, -math.inf), (12, math.inf),
                         (7, 0.0), (7, -1.0), (8, math.nan)):
        yield (f"set_state held[{entry}]={value}",
               lambda law, entry=entry, value=value: _set_held(law, {0: 2.0, 1: -0.5, 7: -0.25,
                                                                     entry: value}))
    yield "set_state unused slot", lambda law: _set_held(law, {0: 1.0, 7: math.nan, 8: math.nan})


def adaptive_part(law) -> int:
    """The length of the adaptive part of law's state: 6 (adaptive) or 0 (baseline)."""
    return 6 if isinstance(law, AdaptiveFTCLaw) or getattr(law, "kind", "") == "adaptive" else 0


def _set_held(law, entries: dict):
    """set_state with the estimator's state entries changed (those that exist in its mode),
    then the state read back."""
    s = law.get_state()
    offset = adaptive_part(law)
    for entry, value in entries.items():
        if offset + entry < len(s):
            s[offset + entry] = value
    law.set_state(s)
    return law.get_state()


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("mode", MODES)
def test_bad_calls_same_error_and_no_trace(lib, kind, mode):
    """Every bad call gives the same outcome (the same message, or the same result), and a
    refused call leaves the two states equal (evaluate after it agrees too)."""
    gains = dict(PAPER_GAINS, phi=(1.0, 0.001, 0.001))
    for label, call in _bad_calls():
        py, c = make_both(lib, kind, gains, PAPER_DESIGN, derivative_mode=mode)
        py_outcome, c_outcome = outcome(lambda: call(py)), outcome(lambda: call(c))
        assert c_outcome == py_outcome, label
        assert bits(c.get_state()) == bits(py.get_state()), label
        later = 10.0
        assert outcome(lambda: c.evaluate(later, PAPER_M)) == \
            outcome(lambda: py.evaluate(later, PAPER_M)), label


@given(kind=st.sampled_from(list(KINDS)), mode=st.sampled_from(MODES), t=st.floats(),
       H=st.floats(), entry=st.integers(0, 10), value=st.floats(),
       held_at=st.one_of(st.none(), st.floats(-1e3, 1e3)))
@settings(max_examples=400, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
def test_any_time_step_and_measurement_same_outcome(lib, kind, mode, t, H, entry, value, held_at):
    """Any float as t, H and one measurement (after a step from held_at, if any): evaluate and
    do_step give the same result or the same message, and the same state after."""
    gains = dict(PAPER_GAINS, phi=(2.0, 0.001, 0.001))
    py, c = make_both(lib, kind, gains, PAPER_DESIGN, derivative_mode=mode)
    if held_at is not None:
        py.do_step(held_at, 1e-3, PAPER_M)
        c.do_step(held_at, 1e-3, PAPER_M)
    m = list(PAPER_M)
    m[entry] = value
    assert outcome(lambda: c.evaluate(t, m)) == outcome(lambda: py.evaluate(t, m))
    assert outcome(lambda: c.do_step(t, H, m)) == outcome(lambda: py.do_step(t, H, m))
    assert bits(c.get_state()) == bits(py.get_state())
