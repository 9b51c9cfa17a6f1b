"""Every FMU of the project validates and simulates on its own, in a process where neither this
project nor pythonfmu can be imported from the host installation: only fmpy, numpy and scipy.
(The Reference-FMUs' rule: each model validated and simulated by itself.)"""

from __future__ import annotations

import re
import subprocess
import sys

from fmpy.validation import validate_fmu
import pytest

from fmus.blocks import BLOCKS

FMUS = tuple(BLOCKS)

# Runs in a fresh interpreter: refuses any import of the project's packages or pythonfmu that
# would come from the host's site-packages (or the source tree) instead of the FMU itself.
_ISOLATED_RUN = r'''
import importlib.abc, importlib.machinery, sys
BLOCKED = ("fmus", "orchestration", "pythonfmu")

class HostImportBlocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] not in BLOCKED:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        origin = (spec.origin or "") if spec else "another finder"
        if spec is None or "/resources/" not in origin:
            raise ImportError(f"{name} imported from the host ({origin}), not from the FMU")
        return spec

sys.meta_path.insert(0, HostImportBlocker())
sys.path = [p for p in sys.path if p not in ("", ".")]
import fmpy
result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.05, output_interval=0.01)
loaded = sorted({m.split(".")[0] for m in sys.modules if m.split(".")[0] in BLOCKED or "_bundle" in m})
print("rows", len(result), "modules", " ".join(loaded), flush=True)
import os
os._exit(0)  # no interpreter teardown: see fmi_harness.module_command
'''


@pytest.mark.parametrize("identifier", FMUS)
def test_fmu_validates(fmu_dir, identifier):
    assert validate_fmu(str(fmu_dir / f"{identifier}.fmu")) == []


@pytest.mark.parametrize("identifier", FMUS)
def test_fmu_runs_without_the_project_or_pythonfmu_installed(fmu_dir, tmp_path, identifier):
    done = subprocess.run([sys.executable, "-c", _ISOLATED_RUN, str(fmu_dir / f"{identifier}.fmu")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    rows, modules = done.stdout.split("modules")
    assert rows.split()[1] == "6"
    # the FMU's own bundle and its embedded copy of pythonfmu were used, nothing else
    bundles = [m for m in modules.split() if m.endswith("_bundle")]
    assert len(bundles) == 1 and re.fullmatch(f"_{identifier.lower()}_[0-9a-f]{{12}}_bundle",
                                              bundles[0]), bundles
    assert "fmus" not in modules.split() and "orchestration" not in modules.split()


#: the FMI 2.0 types of variables and calls, and a value of each for fmi2Set<Type>
TYPES = {"Real": 1.0, "Integer": 1, "Boolean": True, "String": "1"}


def _same(a, b) -> bool:
    return a == b or (a != a and b != b)


@pytest.mark.parametrize("identifier", FMUS)
def test_every_call_of_another_type_is_refused_with_fmi2_error(fmu_dir, identifier):
    """fmi2Get<Type> and fmi2Set<Type> on the valueReference of a variable of another type (and
    on one of no variable): fmi2Error, the C twins' message (logged with loggingOn off), no
    effect: every value as it was, initialization and a step still work. (pythonfmu would take
    fmi2SetBoolean(True) on the Real M as M = 1.0; an exception would be fmi2Fatal.)"""
    from fmi_harness import STATUS_ERROR, FMICallException, FMUInstance

    with FMUInstance(fmu_dir / f"{identifier}.fmu", logging_on=False) as fmu:
        fmu.setup()
        fmu.enter_initialization()
        variables = list(fmu.md.modelVariables)
        names = [v.name for v in variables]
        before = fmu.get(names)
        cases = [(v.valueReference, kind) for v in variables for kind in TYPES if kind != v.type]
        cases += [(10**6, kind) for kind in TYPES]
        assert {kind for _, kind in cases} == set(TYPES)
        for vr, kind in cases:
            article = "an" if kind == "Integer" else "a"
            for call, args in ((f"get{kind}", ([vr],)), (f"set{kind}", ([vr], [TYPES[kind]]))):
                seen = len(fmu.messages)
                with pytest.raises(FMICallException) as info:
                    getattr(fmu.fmu, call)(*args)
                assert info.value.status == STATUS_ERROR, (call, vr)
                assert [(status, text) for status, _, text in fmu.messages[seen:]] == [
                    (STATUS_ERROR, f"{fmu.name}: fmi2{call[:3].title()}{kind}: {vr} is not the "
                                   f"value reference of {article} {kind} variable")]
        after = fmu.get(names)
        assert [n for n, a, b in zip(names, before, after) if not _same(a, b)] == []
        fmu.exit_initialization()
        fmu.do_step(0.0, 1e-3)
