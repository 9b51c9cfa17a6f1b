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


@pytest.mark.parametrize("identifier", FMUS)
def test_calls_with_wrong_value_references_are_refused_not_fatal(fmu_dir, identifier):
    """pythonfmu turns a Python exception into fmi2Fatal, and freeing an instance after that
    releases its Python objects twice (a crash of the host). The adapters refuse instead: the
    call returns, the error is logged, the next doStep discards."""
    from fmpy.fmi1 import FMICallException

    from fmi_harness import FMUInstance

    with FMUInstance(fmu_dir / f"{identifier}.fmu") as fmu:
        fmu.initialize()
        integer_vr = next(v.valueReference for v in fmu.md.modelVariables if v.type == "Integer"
                          ) if any(v.type == "Integer" for v in fmu.md.modelVariables) else 10**6
        values = fmu.fmu.getReal([integer_vr, 10**6])   # no such Real variables
        assert all(v != v for v in values)              # NaN, not a crash
        fmu.fmu.setReal([10**6], [1.0])
        with pytest.raises(FMICallException) as info:
            fmu.do_step(0.0, 1e-3)
        assert info.value.status == 2
        assert any("valueReference" in e for e in fmu.errors())
