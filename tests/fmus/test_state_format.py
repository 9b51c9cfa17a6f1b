"""Serialized FMU states are data, never code.

The format (``fmus/_fmi/state_format.py``) is checked against its written specification, built
here byte by byte with ``struct`` and ``zlib``. Through fmpy, for all four pythonfmu FMUs and
the C actuator: a serialized state restores a fresh instance exactly; random bytes, a truncated
state, a crafted pickle (which would create a marker file), a state of another FMU or another
GUID, a state of another format version and a well-formed state with impossible values are
refused with an error-level message, leave the FMU's state as it was (pythonfmu FMUs: the next
doStep discards; the C FMU: fmi2DeSerializeFMUstate returns fmi2Error and it keeps working),
and never crash the host; nor do 120 random mutations of a state behind a valid checksum per
FMU. The hostile cases run in a subprocess, where a crash would show.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import random
import shutil
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

from fmi_harness import FMUInstance, STATUS_DISCARD, STATUS_ERROR, model_description
from fmus._fmi.state_format import StateFormatError, decode, encode
from fmus.blocks import BLOCKS
from fmus.native import NATIVE_BLOCKS
from state_bytes import HOSTILE_SCRIPT, real_inputs, serialized_state

ROOT = Path(__file__).resolve().parents[2]
TESTS = Path(__file__).resolve().parents[1] / "support"  # the helpers a subprocess imports
PYTHON_FMUS = tuple(BLOCKS)
H = 1e-3
_has_gcc = shutil.which("gcc") is not None


@pytest.fixture(scope="module")
def fmus(fmu_dir, request) -> dict[str, Path]:
    """The four pythonfmu FMUs and, where gcc is found, their C twins (conftest's native_dir)."""
    paths = {name: fmu_dir / f"{name}.fmu" for name in PYTHON_FMUS}
    if _has_gcc:
        native = request.getfixturevalue("native_dir")
        paths.update({name: native / f"{name}.fmu" for name in NATIVE_FMUS})
    return paths


NATIVE_FMUS = tuple(NATIVE_BLOCKS)
ALL_FMUS = [*PYTHON_FMUS, *(pytest.param(name, marks=pytest.mark.skipif(
    not _has_gcc, reason="the native FMUs need gcc")) for name in NATIVE_FMUS)]


# ------------------------------------------------------------------ the format itself
def _spec_bytes(version: int, identifier: str, guid: str, fields: list[tuple]) -> bytes:
    """A state built from the specification in state_format's docstring (not its code)."""
    body = b""
    for text in (identifier, guid):
        body += struct.pack("<H", len(text.encode())) + text.encode()
    body += struct.pack("<I", len(fields))
    for name, kind, count, data in fields:
        body += struct.pack("<H", len(name)) + name.encode() + struct.pack("<BI", kind, count) + data
    head = b"\x89TCS\r\n\x1a\n" + struct.pack("<II", version, 16 + len(body) + 4)
    return head + body + struct.pack("<I", zlib.crc32(head + body))


SAMPLE = {"time": -0.0, "failure": None, "inputs": [1.5, math.inf, -2.25e-300],
          "core": [], "parameters/mode": 2, "parameters/healthy": True, "note": "θ ok"}
SAMPLE_SPEC = [("time", 1, 1, struct.pack("<d", -0.0)), ("failure", 0, 0, b""),
               ("inputs", 2, 3, struct.pack("<3d", 1.5, math.inf, -2.25e-300)),
               ("core", 2, 0, b""), ("parameters/mode", 3, 1, struct.pack("<q", 2)),
               ("parameters/healthy", 4, 1, b"\x01"), ("note", 5, 5, "θ ok".encode())]


def test_encoding_follows_the_specification():
    assert encode("Model", "{g}", SAMPLE) == _spec_bytes(1, "Model", "{g}", SAMPLE_SPEC)


def test_decoding_gives_the_values_back_bit_for_bit():
    decoded = decode(_spec_bytes(1, "Model", "{g}", SAMPLE_SPEC))
    assert (decoded.model_identifier, decoded.guid) == ("Model", "{g}")
    assert decoded.fields == SAMPLE
    assert math.copysign(1.0, decoded.fields["time"]) == -1.0     # -0.0 stays -0.0
    nan = decode(encode("M", "", {"x": [math.nan]})).fields["x"][0]
    assert struct.pack("<d", nan) == struct.pack("<d", math.nan)


def test_every_truncation_and_every_flipped_byte_is_refused():
    data = _spec_bytes(1, "Model", "{g}", SAMPLE_SPEC)
    for length in range(len(data)):
        with pytest.raises(StateFormatError):
            decode(data[:length])
    for position in range(len(data)):
        damaged = bytearray(data)
        damaged[position] ^= 0x01
        with pytest.raises(StateFormatError):
            decode(bytes(damaged))


@pytest.mark.parametrize("data, words", [
    (_spec_bytes(0, "Model", "{g}", SAMPLE_SPEC), "format version 0"),
    (_spec_bytes(2, "Model", "{g}", SAMPLE_SPEC), "format version 2"),
    (_spec_bytes(1, "M", "", [("x", 9, 1, b"\0" * 8)]), "kind 9"),
    (_spec_bytes(1, "M", "", [("x", 1, 2, b"\0" * 16)]), "count 2"),
    (_spec_bytes(1, "M", "", [("x", 2, 2 ** 31, b"")]), "only 0 are left"),
    (_spec_bytes(1, "M", "", [("x", 4, 1, b"\x02")]), "boolean byte 2"),
    (_spec_bytes(1, "M", "", [("x", 0, 0, b""), ("x", 0, 0, b"")]), "appears twice"),
    (_spec_bytes(1, "M", "", [("x", 5, 1, b"\xff")]), "not UTF-8"),
    (pickle.dumps({"time": 0.0}), "magic"),
])
def test_malformed_states_are_refused_saying_why(data, words):
    with pytest.raises(StateFormatError, match=words):
        decode(data)


# ------------------------------------------------------------------ through fmpy


def _outputs(fmu: Path) -> list[str]:
    return [v.name for v in model_description(fmu).modelVariables if v.causality == "output"]


def _run(instance, inputs, outputs, first: int, last: int) -> list[list[float]]:
    """Steps first..last-1 of H with inputs that vary in time; the outputs after each step."""
    trace = []
    for k in range(first, last):
        instance.set({name: math.sin(30.0 * k * H + j) for j, name in enumerate(inputs)})
        instance.do_step(k * H, H)
        trace.append(instance.get(outputs))
    return trace


@pytest.mark.parametrize("identifier", ALL_FMUS)
def test_a_serialized_state_restores_a_fresh_instance_exactly(fmus, identifier):
    fmu = fmus[identifier]
    inputs, outputs = real_inputs(fmu), _outputs(fmu)
    with FMUInstance(fmu) as instance:
        instance.initialize(0.0)
        _run(instance, inputs, outputs, 0, 20)
        state = instance.get_state()
        data = instance.serialize(state)
        instance.free_state(state)
        continued = _run(instance, inputs, outputs, 20, 40)
        assert instance.errors() == []
    decoded = decode(data)     # whose state it is, as the model description says
    md = model_description(fmu)
    assert (decoded.model_identifier, decoded.guid) == (md.coSimulation.modelIdentifier, md.guid)
    with FMUInstance(fmu) as fresh:
        fresh.initialize(0.0)
        restored = fresh.deserialize(data)
        fresh.set_state(restored)
        fresh.free_state(restored)
        assert _run(fresh, inputs, outputs, 20, 40) == continued
        assert fresh.errors() == []
    assert continued[0] != continued[-1]


class _MarkerPayload:
    """Unpickling this creates the file ``path``: what a crafted state would run."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return open, (self.path, "w")


def _reencoded(data: bytes, **changes) -> bytes:
    """``data`` decoded and encoded again with ``changes`` (a valid checksum: a forgery)."""
    decoded = decode(data)
    fields = dict(decoded.fields, **changes.pop("fields", {}))
    return encode(changes.get("model_identifier", decoded.model_identifier),
                  changes.get("guid", decoded.guid), fields)


def _other_fmu(identifier: str) -> str:
    return "FaultyActuator" if identifier != "FaultyActuator" else "TimoshenkoArm"


def _hostile_bytes(fmus, identifier, marker: Path) -> dict[str, tuple[bytes, str]]:
    """case -> (bytes that are no state of this FMU, words the error message must contain)."""
    own = serialized_state(fmus[identifier])
    other = _other_fmu(identifier)
    return {
        "random bytes": (os.urandom(len(own)), "magic"),
        "truncated": (own[:len(own) // 2], "truncated"),
        "crafted pickle": (pickle.dumps(_MarkerPayload(marker)), "magic"),
        "another FMU": (serialized_state(fmus[other]), "not " + identifier
                        if identifier in NATIVE_FMUS else f"state of {other}"),
    }


def _forged_states(fmus, identifier) -> dict[str, tuple[bytes, str]]:
    """case -> (well-formed bytes of the format, with something wrong; the words expected)."""
    own = serialized_state(fmus[identifier])
    head, tail = own[:16], own[16:]
    older = bytearray(head[:8] + struct.pack("<I", 0) + head[12:] + tail[:-4])
    older += struct.pack("<I", zlib.crc32(bytes(older)))
    size = len(decode(own).fields["core"] or [0.0, 0.0])
    return {
        "flipped byte": (own[:-20] + bytes([own[-20] ^ 0x10]) + own[-19:], "checksum"),
        "another GUID": (_reencoded(own, guid="{00000000-0000-0000-0000-000000000000}"),
                         "GUID"),
        "format version 0": (bytes(older), "format version 0"),
        "impossible values": (_reencoded(own, fields={"core": [1.0] * (size + 1)}), "core"),
    }


def _run_hostile(fmu: Path, cases: dict, tmp_path: Path) -> dict:
    """What the FMU did with each case, run in a subprocess (its status shows a crash)."""
    case_file = tmp_path / "cases.json"
    case_file.write_text(json.dumps({case: data.hex() for case, (data, _) in cases.items()}))
    done = subprocess.run([sys.executable, "-c", HOSTILE_SCRIPT, str(TESTS), str(ROOT), str(fmu),
                           str(case_file), json.dumps(real_inputs(fmu))],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"the host process died ({done.returncode}):\n{done.stderr[-3000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def _assert_refused(identifier: str, cases: dict, report: dict) -> None:
    for case, (_, words) in cases.items():
        result = report[case]
        assert result["unchanged"], (case, result)
        assert any(words in text for text in result["errors"]), (case, words, result["errors"])
        if identifier in NATIVE_FMUS:   # fmi2Error from the call itself; keeps working
            assert (result["deserialize"], result["next_step"]) == (STATUS_ERROR, "ok"), (case, result)
        else:    # pythonfmu: deserialize cannot log (a call on the class); the set refuses with
            # fmi2Error (fmus/status_layer.c), doStep discards
            assert result["deserialize"] == "ok" and result["set"] == STATUS_ERROR, (case, result)
            assert result["next_step"] == STATUS_DISCARD, (case, result)


def test_the_crafted_pickle_would_run_code(tmp_path):
    """The payload is a real attack: unpickled, it creates the marker (so the FMU tests below
    can fail)."""
    marker = tmp_path / "ran"
    pickle.loads(pickle.dumps(_MarkerPayload(marker)))
    assert marker.exists()


@pytest.mark.parametrize("identifier", ALL_FMUS)
def test_bytes_that_are_no_state_of_the_fmu_are_refused_and_run_nothing(fmus, identifier, tmp_path):
    marker = tmp_path / "code-from-a-state-ran"
    cases = _hostile_bytes(fmus, identifier, marker)
    report = _run_hostile(fmus[identifier], cases, tmp_path)
    assert not marker.exists(), "a serialized state ran code"
    _assert_refused(identifier, cases, report)


@pytest.mark.parametrize("identifier", ALL_FMUS)
def test_forged_and_damaged_states_are_refused(fmus, identifier, tmp_path):
    cases = _forged_states(fmus, identifier)
    _assert_refused(identifier, cases, _run_hostile(fmus[identifier], cases, tmp_path))


@pytest.mark.skipif(not _has_gcc, reason="the native FMU needs gcc")
def test_the_c_actuator_refuses_its_old_raw_struct_state(fmus, tmp_path):
    """Before format version 1 the C FMU took a 4-byte tag and its State struct's raw bytes;
    such bytes (here with an out-of-range phase) are refused, not copied in."""
    old = struct.pack("<I", 0x46414331) + b"\x7f" * 232
    cases = {"old layout": (old, "magic")}
    _assert_refused("FaultyActuatorC", cases, _run_hostile(fmus["FaultyActuatorC"], cases, tmp_path))


def _mutations(data: bytes, count: int, seed: int) -> dict[str, tuple[bytes, str]]:
    """``count`` forgeries of ``data``: bytes changed, cut or inserted behind a valid header
    and checksum, so that the parser itself (every length, kind and count) is exercised."""
    rng = random.Random(seed)
    cases = {}
    for index in range(count):
        body = bytearray(data[16:-4])
        for _ in range(rng.randint(1, 4)):
            position = rng.randrange(len(body))
            action = rng.choice(("set", "cut", "insert"))
            if action == "set":
                body[position] = rng.choice((0, 1, 2, 0x7F, 0xFF, rng.randrange(256)))
            elif action == "cut":
                del body[position:position + rng.randint(1, 16)]
            else:
                body[position:position] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 9)))
        head = data[:12] + struct.pack("<I", 16 + len(body) + 4)
        forged = head + bytes(body)
        cases[f"mutation {index}"] = (forged + struct.pack("<I", zlib.crc32(forged)), "")
    return cases


@pytest.mark.parametrize("identifier", ALL_FMUS)
def test_mutated_states_with_valid_checksums_never_crash_the_host(fmus, identifier, tmp_path):
    cases = _mutations(serialized_state(fmus[identifier]), 120, seed=13)
    report = _run_hostile(fmus[identifier], cases, tmp_path)
    refusals = 0
    for case, result in report.items():   # a forgery may be applied (a changed value), or refused
        if identifier in NATIVE_FMUS:
            assert result["deserialize"] in ("ok", STATUS_ERROR), (case, result)
            refused = result["deserialize"] == STATUS_ERROR
            assert result["next_step"] in ("ok", STATUS_ERROR), (case, result)
        else:
            assert result["deserialize"] == "ok" and result["set"] in ("ok", STATUS_ERROR), \
                (case, result)
            refused = result["set"] == STATUS_ERROR
            assert refused == any("fmi2SetFMUstate" in text for text in result["errors"])
            assert result["next_step"] in ("ok", STATUS_DISCARD), (case, result)
        if refused:
            assert result["unchanged"], (case, result)
        refusals += refused
    print(f"{identifier}: {refusals} of {len(cases)} mutations refused")
    assert 0 < refusals
