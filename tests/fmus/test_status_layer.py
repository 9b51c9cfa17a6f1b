"""The pythonfmu FMUs' status layer (fmus/status_layer.c): errors reach any host's logger whatever
``loggingOn`` is, and a refused value fails the call that applies it with fmi2Error.

pythonfmu 0.7 alone returns fmi2OK from fmi2ExitInitializationMode with a bad parameter and
logs to nobody unless ``loggingOn``: ``fmpy simulate TimoshenkoArm.fmu --start-values M -1``
exited 0 with rows of NaN and no message.
"""

from __future__ import annotations

import pytest
from fmpy import simulate_fmu

from fmi_harness import STATUS_ERROR, FMICallException, FMUInstance
from orchestration import SimulationError, simulate_system

M_REFUSED = "M = -1.0 is out of range: must be > 0 (tip payload mass M [kg])"


def test_fmpy_simulate_without_debug_logging_fails_naming_the_parameter(fmu_dir):
    """fmpy's simulate_fmu with debug_logging off (and a logger of the test's: fmpy's printing
    default goes through one process-wide proxy that the harness' instances re-point)."""
    messages = []
    with pytest.raises(FMICallException) as failure:
        simulate_fmu(str(fmu_dir / "TimoshenkoArm.fmu"), start_values={"M": -1.0},
                     stop_time=0.01, debug_logging=False,
                     logger=lambda _env, _name, status, _category, text: messages.append(
                         (status, text.decode())))
    assert (failure.value.function, failure.value.status) == ("fmi2ExitInitializationMode",
                                                              STATUS_ERROR)
    assert [(status, text.split(": ", 1)[1]) for status, text in messages] == [
        (STATUS_ERROR, f"invalid parameter: {M_REFUSED}")]


@pytest.mark.parametrize("logging_on", [False, True])
def test_each_error_reaches_the_logger_once_whatever_logging_on(fmu_dir, logging_on):
    with FMUInstance(fmu_dir / "TimoshenkoArm.fmu", logging_on=logging_on) as fmu:
        fmu.setup()
        fmu.enter_initialization()
        fmu.set({"M": -1.0})
        with pytest.raises(FMICallException) as failure:
            fmu.exit_initialization()
        assert failure.value.status == STATUS_ERROR
        assert [(status, text) for status, _, text in fmu.messages] == [
            (STATUS_ERROR, f"{fmu.name}: invalid parameter: {M_REFUSED}")]


def test_a_percent_sign_in_a_message_arrives_as_it_is(fmu_dir):
    """pythonfmu hands a message to the logger as its format string: the layer passes it on
    with each % doubled, so a logger that formats it (fmpy's proxy, which the harness uses) shows
    the text as it is. Every message starts with the instance name, here one with % signs."""
    with FMUInstance(fmu_dir / "TimoshenkoArm.fmu", instance_name="arm 100%s %d",
                     logging_on=False) as fmu:
        fmu.setup()
        fmu.enter_initialization()
        with pytest.raises(FMICallException):
            fmu.fmu.getString([10**6])
        assert [text for _, _, text in fmu.messages] == [
            "arm 100%s %d: fmi2GetString: 1000000 is not the value reference of a String variable"]


def test_the_master_names_the_call_the_parameter_and_its_range(fmu_dir, tmp_path):
    """A right crossing below the left one passes every declared range and the master's
    checks; the actuator refuses it at fmi2ExitInitializationMode, the call that applies it."""
    with pytest.raises(SimulationError) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=tmp_path, figures=False,
                        set={"actuator.tip_force_right_crossing": -0.5})
    error = info.value
    assert error.block == "actuator" and error.time == 0.0
    assert "fmi2ExitInitializationMode failed with status 3 (error)" in str(error)
    assert ("tip_force_right_crossing = -0.5 must be greater than tip_force_left_crossing = -0.3 "
            "(backlash crossings A_r > A_l)") in str(error)


def test_without_a_compiler_the_fmu_keeps_pythonfmus_binary_with_one_warning(tmp_path,
                                                                              monkeypatch, capsys):
    """No C compiler (CC names none): the build still gives a working FMU, pythonfmu's own
    binary unchanged, and says once what is lost; with the compiler the layer takes the
    binary's name and pythonfmu's library moves beside it."""
    import zipfile

    from fmus import status_layer
    from fmus.build import build_fmu

    monkeypatch.setenv("CC", "no-such-compiler-anywhere")
    status_layer._warn_no_compiler.cache_clear()
    bare = build_fmu("FaultyActuator", tmp_path / "bare")
    build_fmu("FaultyActuator", tmp_path / "bare2")
    warnings = [line for line in capsys.readouterr().err.splitlines()
                if "no-such-compiler-anywhere" in line]
    assert len(warnings) == 1 and "without their status layer" in warnings[0]
    with zipfile.ZipFile(bare) as archive:
        names = archive.namelist()
    assert "binaries/linux64/FaultyActuator.so" in names
    assert "binaries/linux64/libpythonfmu-export.so" not in names
    monkeypatch.delenv("CC")
    if status_layer.shutil.which("gcc") is None:
        pytest.skip("gcc builds the layer")
    layered = build_fmu("FaultyActuator", tmp_path / "layered")
    with zipfile.ZipFile(bare) as a, zipfile.ZipFile(layered) as b:
        assert b.read("binaries/linux64/libpythonfmu-export.so") == \
            a.read("binaries/linux64/FaultyActuator.so")
        assert b.read("binaries/linux64/FaultyActuator.so") != \
            a.read("binaries/linux64/FaultyActuator.so")
