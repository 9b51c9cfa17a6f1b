"""The project's FMUs and SSP systems in FMI masters this project did not write.

Three third-party masters, all installable from PyPI (``pip install -e '.[interop]'``):

* **libcosim** (``libcosimpy``): the Open Simulation Platform's C++ co-simulation library;
* **ecos** (``ecospy``): a C++ co-simulation engine, through its Python API and through its
  native command-line binary ``ecos`` shipped inside the wheel (not a Python process). Both link
  ``libtbb.so.12``, which PyPI's ``tbb`` wheel (in the extra) installs into the environment's
  ``lib`` folder: :func:`tbb_library` finds it, and it is preloaded for ecospy and put on the
  binary's ``LD_LIBRARY_PATH``, so no system package is needed;
* **fmpy.ssp**: fmpy's own SSP 1.0 runner.

Each ``run_*`` function runs an ``.ssp`` archive written by ``timoshenko-cosim ssp`` (unchanged)
and returns a structured array shaped like the project's master's ``signals``: a ``time``
column and one ``component.variable`` column per requested variable, one row per communication
point t_k = k*step for k = 1..N (the values each master reports after its k-th step).

How they exchange values (all three are Jacobi-style masters: every block steps on the values
read at the previous communication point, so each direct feedthrough adds one step of delay):

=============  ========================================================  ===================
master         initial values at t_0                                     clock
=============  ========================================================  ===================
libcosim       propagated through the connections (as Gauss-Seidel)      integer nanoseconds
ecos           propagated through the connections (as Gauss-Seidel)      t += h (accumulates)
fmpy.ssp       none: every input starts at 0.0 in the first step         t += h (accumulates)
=============  ========================================================  ===================

A clock that adds h at every step drifts by ulps: 2000 additions of 0.5 ms give 1 - 5e-14 s,
so an event at t_f = 1 s (the actuator failure: effectiveness 1 for t < t_f) is seen one step
late, at t_f + h. :func:`project_reference` runs the project's own master with the matching
convention (``ordering="jacobi"`` and its ``initial_exchange``, optionally t_f moved half a
step to fail at the same step) so that a comparison isolates the master. :func:`run_isolated`
runs each third-party master in its own Python process.

pythonfmu FMUs run an embedded CPython. In a Python host (libcosimpy, ecospy, fmpy) they share
the host's interpreter; in a native host (the ``ecos`` binary) they need libpython preloaded and
the interpreter pointed at the environment that has numpy and scipy: :func:`host_env` (the
``timoshenko-cosim host-env`` command) gives those variables. The C actuator FMU
(``timoshenko-cosim build --native``) needs none of this.
"""

from __future__ import annotations

import glob
import os
import shlex
import shutil
import site
import stat
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

from ..master.timegrid import step_count

__all__ = [
    "MASTERS", "host_env", "import_ecospy", "tbb_library", "tbb_environment", "format_host_env", "ecos_binary", "ssp_parameters",
    "run_libcosim", "run_ecospy", "run_ecos_cli", "run_fmpy_ssp", "run_master",
    "ecos_simulate_command", "read_ecos_result",
    "project_reference", "INITIAL_EXCHANGE",
]

#: True in ``python -m orchestration.export.masters`` (one run per process, see :func:`main`)
_CHILD = False

#: the third-party masters, by the name the tests and the notes use
MASTERS = ("libcosim", "ecospy", "ecos-cli", "fmpy.ssp")

#: master -> the project master's ``initial_exchange`` that reproduces its start
INITIAL_EXCHANGE = {"libcosim": "gauss-seidel", "ecospy": "gauss-seidel",
                    "ecos-cli": "gauss-seidel", "fmpy.ssp": "none"}


# ---------------------------------------------------------------------------- host environment
TBB_SONAME = "libtbb.so.12"


def tbb_library() -> Path | None:
    """``libtbb.so.12`` from PyPI's ``tbb`` wheel (``<prefix>/lib``), or None where it is not
    installed (then the system's, e.g. Debian's libtbb12, must serve)."""
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix)):
        candidate = Path(prefix) / "lib" / TBB_SONAME
        if candidate.is_file():
            return candidate
    return None


def _load_tbb() -> None:
    """Load the wheel's libtbb into this process before ecospy's extension needs it: the dynamic
    linker then resolves ecospy's ``libtbb.so.12`` to the loaded library by its soname."""
    import ctypes

    library = tbb_library()
    if library is not None:
        ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)


def import_ecospy():
    """The ``ecospy`` module, the tbb wheel's libtbb loaded first (:func:`_load_tbb`). ImportError
    where ecospy is not installed, and also where its library cannot load (the loader's OSError:
    no ``libtbb.so.12`` from the wheel nor the system, or a damaged one), naming the library and
    the extra."""
    try:
        _load_tbb()
        import ecospy
    except OSError as error:
        raise ImportError(f"ecospy is installed but cannot load its library: {error} (the "
                          f"interop extra's tbb wheel installs {TBB_SONAME}: "
                          "pip install -e '.[interop]')") from error
    return ecospy


def tbb_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The LD_LIBRARY_PATH (extending ``base``'s, default ``os.environ``) that lets the native
    ``ecos`` binary find the tbb wheel's ``libtbb.so.12``; empty where the wheel is missing.
    All the binary needs for a native FMU (the C actuator); pythonfmu FMUs need :func:`host_env`."""
    library = tbb_library()
    if library is None:
        return {}
    base = os.environ if base is None else base
    folder = str(library.parent)
    rest = [p for p in base.get("LD_LIBRARY_PATH", "").split(":") if p and p != folder]
    return {"LD_LIBRARY_PATH": ":".join([folder] + rest)}


def _libpython() -> Path | None:
    """The shared libpython of this interpreter (None for a statically linked one)."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and name.endswith((".so", ".dylib")) or (name and ".so." in name):
            path = Path(libdir) / name
            if path.is_file():
                return path.resolve()
    return None


def host_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment variables a non-Python host (e.g. the ``ecos`` binary) needs to run the
    project's pythonfmu FMUs with this interpreter and its packages (numpy, scipy).

    * ``LD_PRELOAD``: this interpreter's libpython (pythonfmu's binary does not link it);
    * ``PATH``: this environment's ``bin`` first, so the embedded interpreter finds its home;
    * ``PYTHONHOME``: the base installation's prefix (its standard library);
    * ``PYTHONPATH``: this environment's site-packages (numpy, scipy; pythonfmu itself is
      bundled inside each FMU);
    * ``LD_LIBRARY_PATH``: the tbb wheel's folder first, where it is installed (the ``ecos``
      binary links ``libtbb.so.12``).

    ``base`` (default ``os.environ``) supplies the PATH, LD_PRELOAD and LD_LIBRARY_PATH to extend. Raises
    RuntimeError if this interpreter has no shared libpython.
    """
    base = dict(os.environ if base is None else base)
    library = _libpython()
    if library is None:
        raise RuntimeError(
            f"{sys.executable} has no shared libpython (built without --enable-shared): a "
            "native host cannot embed it; use a Python built with a shared library")
    preload = [str(library)] + [p for p in base.get("LD_PRELOAD", "").split(":")
                                if p and Path(p).name != library.name]
    bin_dir = str(Path(sys.executable).parent)
    path = [bin_dir] + [p for p in base.get("PATH", "").split(os.pathsep) if p and p != bin_dir]
    packages = [p for p in site.getsitepackages() if Path(p).is_dir()]
    return {
        "LD_PRELOAD": ":".join(preload),
        "PATH": os.pathsep.join(path),
        "PYTHONHOME": sys.base_prefix,
        "PYTHONPATH": os.pathsep.join(packages),
        **tbb_environment(base),
    }


def format_host_env(env: dict[str, str] | None = None) -> str:
    """``export NAME=value`` lines for a POSIX shell: ``eval "$(timoshenko-cosim host-env)"``.

    PATH and LD_PRELOAD are prepended to the shell's own values at evaluation time."""
    env = host_env(base={}) if env is None else env
    lines = []
    for name, value in env.items():
        if name in ("PATH", "LD_PRELOAD", "LD_LIBRARY_PATH"):
            separator = os.pathsep if name == "PATH" else ":"
            lines.append(f"export {name}={shlex.quote(value)}${{{name}:+{separator}${name}}}\n")
        else:
            lines.append(f"export {name}={shlex.quote(value)}\n")
    return "".join(lines)


def ecos_binary() -> Path:
    """The native ``ecos`` command-line binary inside the ecospy wheel, made executable (pip
    installs it without the execute bit). Raises ImportError without ecospy."""
    import importlib.util

    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("ecospy is not installed: pip install -e '.[interop]'")
    binary = Path(list(spec.submodule_search_locations)[0]) / "binaries" / "ecos"
    if not binary.is_file():
        raise FileNotFoundError(f"{binary} is missing from the ecospy installation")
    if not os.access(binary, os.X_OK):
        try:
            binary.chmod(binary.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        except OSError:  # read-only installation: use an executable copy
            copy = Path(tempfile.gettempdir()) / f"timoshenko-ecos-{os.getuid()}" / "ecos"
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(binary, copy)
            copy.chmod(0o755)
            binary = copy
    return binary


# ---------------------------------------------------------------------------- SSP helpers
def ssp_parameters(ssp: Path | str) -> dict[str, dict[str, object]]:
    """component -> {parameter: typed value} from the .ssp's inline ParameterBindings."""
    from ..system.ssp import opened_system

    with opened_system(ssp) as system:
        return {c.name: dict(c.parameters) for c in system.components}


def _parameter_set_names(ssp: Path | str) -> list[str]:
    """The names of the ssv:ParameterSets bound in the .ssp (in document order, unique)."""
    import zipfile

    from lxml import etree

    from ..system.ssp import NS

    with zipfile.ZipFile(ssp) as archive:
        root = etree.fromstring(archive.read("SystemStructure.ssd"))
    names = []
    for element in root.iterfind(".//ssv:ParameterSet", NS):
        name = element.get("name")
        if name and name not in names:
            names.append(name)
    return names


def _steps(stop_time: float, step: float, start_time: float = 0.0) -> int:
    return step_count("stop_time - start_time", stop_time, step, start_time)


def _table(times, columns: dict[str, list]) -> np.ndarray:
    dtype = [("time", float)] + [(name, float) for name in columns]
    table = np.zeros(len(times), dtype=dtype)
    table["time"] = times
    for name, values in columns.items():
        table[name] = values
    return table


def _split(name: str) -> tuple[str, str]:
    if "." not in name:
        raise ValueError(f"variable {name!r}: expected component.variable (e.g. plant.theta)")
    return tuple(name.split(".", 1))  # type: ignore[return-value]


# ---------------------------------------------------------------------------- libcosim
def run_libcosim(ssp: Path | str, step: float, stop_time: float,
                 variables: list[str]) -> np.ndarray:
    """Run ``ssp`` with libcosim's fixed-step algorithm (libcosimpy); the ``variables``
    ("component.variable", Real) after each of its steps."""
    from libcosimpy.CosimEnums import CosimVariableType  # noqa: F401  (fails early if missing)
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    step_ns = round(step * 1e9)
    if abs(step_ns - step * 1e9) > 1e-6:
        raise ValueError(f"step = {step!r} s is not a whole number of nanoseconds (libcosim's clock)")
    n = _steps(stop_time, step)
    execution = CosimExecution.from_ssp_file(str(Path(ssp).resolve()), step_size=step_ns)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    wanted: dict[int, tuple[list[str], list[int]]] = {}
    for name in variables:
        component, variable = _split(name)
        if component not in index:
            raise KeyError(f"libcosim: no component {component!r} in {ssp}")
        slot = index[component]
        if slot not in wanted:
            wanted[slot] = ([], [])
        references = {v.name.decode(): v.reference for v in execution.slave_variables(slot)}
        if variable not in references:
            raise KeyError(f"libcosim: {component} has no variable {variable!r}")
        wanted[slot][0].append(name)
        wanted[slot][1].append(references[variable])
    columns: dict[str, list] = {name: [] for name in variables}
    for k in range(n):
        if not execution.step():
            raise RuntimeError(f"libcosim: step {k + 1} failed: {execution.status()}")
        for slot, (names, references) in wanted.items():
            for name, value in zip(names, observer.last_real_values(slot, references)):
                columns[name].append(value)
    return _table([(k + 1) * step for k in range(n)], columns)


# ---------------------------------------------------------------------------- ecos
def run_ecospy(ssp: Path | str, step: float, stop_time: float, variables: list[str],
               parameter_set: str | None = None) -> np.ndarray:
    """Run ``ssp`` with ecos through its Python API (ecospy); the ``variables`` after each
    step. ``parameter_set``: the ssv:ParameterSet to apply (default: the .ssp's only one;
    ecos applies a parameter set only by name)."""
    ecospy = import_ecospy()
    EcosLib, EcosSimulation = ecospy.EcosLib, ecospy.EcosSimulation

    EcosLib.set_log_level("err")
    if parameter_set is None:
        names = _parameter_set_names(ssp)
        parameter_set = names[0] if len(names) == 1 else None
    n = _steps(stop_time, step)
    columns: dict[str, list] = {name: [] for name in variables}
    identifiers = [(name, "::".join(_split(name))) for name in variables]
    simulation = EcosSimulation(ssp_path=str(Path(ssp).resolve()), step_size=step)
    try:
        simulation.init(0.0, parameter_set)
        for _ in range(n):
            simulation.step(1)
            for name, identifier in identifiers:
                columns[name].append(simulation.get_real(identifier))
        simulation.terminate()
    finally:
        if not _CHILD:  # a child process leaves the teardown to the OS (see main)
            simulation.free()
    return _table([(k + 1) * step for k in range(n)], columns)


def _ecos_xml_name(text: str) -> str:
    from xml.sax.saxutils import quoteattr

    return quoteattr(text)


def ecos_simulate_command(path: Path | str, step: float, stop_time: float, workdir: Path | str,
                          variables: list[str] | None = None,
                          scenario: list[tuple[float, str, float]] | None = None,
                          parameter_set: str | None = None, rtf: float | None = None,
                          launcher: list[str] | None = None) -> list[str]:
    """The ``ecos simulate`` command line for ``path`` (an .ssp, or one .fmu whose instance ecos
    names ``instance``), writing its CsvConfig.xml / Scenario.xml into ``workdir``.

    variables   "component.variable" to log (default: all)
    scenario    (t [s], "component.variable", value) actions: ecos sets the value before the
                step that starts at t
    parameter_set  the ssv:ParameterSet to apply (default: the .ssp's only one; ecos applies
                parameter sets only by name)
    rtf         target real-time factor (default: as fast as possible)
    launcher    the command that starts ecos (default: the binary inside the ecospy wheel); e.g.
                ``["timoshenko-cosim", "host-env", "ecos"]``, the documented command
    The CSV goes to ``workdir/<stem of path>.csv``.
    """
    path = Path(path).resolve()
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    is_ssp = path.suffix.lower() == ".ssp"
    if parameter_set is None and is_ssp:
        names = _parameter_set_names(path)
        parameter_set = names[0] if len(names) == 1 else None
    command = list(launcher) if launcher else [str(ecos_binary())]
    command += ["simulate", "--path", str(path), "--stepSize", repr(step),
                # its clock accumulates t += h: ask for half a step more, so that it does not stop
                # one step early when the sum falls an ulp short of stop_time
                "--stopTime", repr(stop_time + 0.5 * step), "--logLevel", "warn"]
    if variables:
        by_component: dict[str, list[str]] = {}
        for name in variables:
            component, variable = _split(name)
            by_component.setdefault(component, []).append(variable)
        xml = ['<?xml version="1.0" encoding="UTF-8"?>',
               '<ecos:CsvConfig xmlns:ecos="http://github.com/Ecos-platform/libecos/resources/schema/CsvConfig">',
               "  <ecos:components>"]
        for component, names_ in by_component.items():
            xml.append(f"    <ecos:component name={_ecos_xml_name(component)}>")
            xml += [f"      <ecos:variable name={_ecos_xml_name(v)}/>" for v in names_]
            xml.append("    </ecos:component>")
        xml += ["  </ecos:components>", "</ecos:CsvConfig>", ""]
        config = workdir / "CsvConfig.xml"
        config.write_text("\n".join(xml))
        command += ["--csvConfig", str(config)]
    if scenario:
        by_time: dict[float, list[tuple[str, float]]] = {}
        for t, name, value in scenario:
            by_time.setdefault(float(t), []).append(("::".join(_split(name)), float(value)))
        eps = 0.25 * step
        xml = ['<?xml version="1.0" encoding="UTF-8"?>',
               '<ecos:Scenario xmlns:ecos="http://github.com/Ecos-platform/libecos/resources/schema/ScenarioConfig"'
               f' eps="{eps!r}">']
        for t in sorted(by_time):
            xml.append(f'  <ecos:action t="{t!r}">')
            for identifier, value in by_time[t]:
                xml += [f"    <ecos:variable id={_ecos_xml_name(identifier)}>",
                        f'      <ecos:real value="{value!r}"/>', "    </ecos:variable>"]
            xml.append("  </ecos:action>")
        xml += ["</ecos:Scenario>", ""]
        config = workdir / "Scenario.xml"
        config.write_text("\n".join(xml))
        command += ["--scenarioConfig", str(config)]
    if parameter_set:
        command += ["--parameterSet", parameter_set]
    if rtf is not None:
        command += ["--rtf", repr(float(rtf))]
    return command


def read_ecos_result(workdir: Path | str, path: Path | str, step: float, stop_time: float,
                     variables: list[str]) -> np.ndarray:
    """The ``variables`` of an ``ecos simulate`` run of ``path`` from its CSV in ``workdir``,
    one row per step t_1..t_N (for a single .fmu, the component is ``instance``)."""
    csv = Path(workdir) / f"{Path(path).stem}.csv"
    n = _steps(stop_time, step)
    table = _read_ecos_csv(csv)
    rows = table[table["iterations"] >= 1][:n]
    if len(rows) != n:
        raise RuntimeError(f"ecos wrote {len(rows)} steps to {csv}, expected {n}")
    columns = {}
    for name in variables:
        component, variable = _split(name)
        column = f"{component}::{variable}"
        if column not in rows.dtype.names:
            raise KeyError(f"ecos did not log {column} (see {csv})")
        columns[name] = rows[column]
    return _table(rows["iterations"] * step, columns)


def run_ecos_cli(path: Path | str, step: float, stop_time: float, variables: list[str],
                 parameter_set: str | None = None, workdir: Path | str | None = None,
                 env: dict[str, str] | None = None, timeout: float = 600.0,
                 scenario: list[tuple[float, str, float]] | None = None,
                 launcher: list[str] | None = None) -> np.ndarray:
    """Run ``path`` (.ssp or .fmu) with the native ``ecos`` binary (``ecos simulate``) in the
    environment of :func:`host_env` (or ``env``; with a ``launcher``, the current one); the
    ``variables`` from its CSV after each step (see :func:`ecos_simulate_command`).

    The CSV has 6 decimals (ecos prints with ``std::to_string``), so the values are rounded to
    5e-7 absolute. Raises RuntimeError with ecos's output if it fails.
    """
    own = workdir is None
    workdir = Path(tempfile.mkdtemp(prefix="timoshenko_ecos_")) if own else Path(workdir)
    try:
        command = ecos_simulate_command(path, step, stop_time, workdir, variables, scenario,
                                        parameter_set, launcher=launcher)
        if env is None:
            env = dict(os.environ) if launcher else {**os.environ, **host_env()}
        completed = subprocess.run(command, cwd=workdir, env=env, capture_output=True, text=True,
                                   timeout=timeout)
        if completed.returncode != 0:
            raise RuntimeError(f"ecos failed (exit {completed.returncode}):\n$ {shlex.join(command)}\n"
                               f"{completed.stdout[-3000:]}\n{completed.stderr[-3000:]}")
        return read_ecos_result(workdir, path, step, stop_time, variables)
    finally:
        if own:
            shutil.rmtree(workdir, ignore_errors=True)


def _read_ecos_csv(path: Path) -> np.ndarray:
    """ecos's CSV: header ``iterations, time, comp::var[REAL], ...``."""
    with open(path) as handle:
        header = [h.strip() for h in handle.readline().split(",")]
    names = [h.rsplit("[", 1)[0] if h.endswith(("[REAL]", "[INT]", "[BOOL]", "[STR]")) else h
             for h in header]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    table = np.zeros(len(data), dtype=[(name, float) for name in names])
    for i, name in enumerate(names):
        table[name] = data[:, i]
    return table


# ---------------------------------------------------------------------------- fmpy.ssp
def _connected_only(get_connections):
    """fmpy.ssp's ``get_connections`` without its bug for unconnected inputs.

    fmpy 0.3.x pairs *every* input connector of a component with a source: for an input that no
    connection ends at, it reuses the source found for the previous input (its ``start_p`` is
    not reset), so the plant's unconnected ``*_disturbance`` inputs receive the hub torque and
    the closed loop blows up. This wrapper drops the pairs whose input is not connected.
    """
    from fmpy.ssp.ssd import System

    def connected_inputs(system, found):
        for c in system.connections:
            found.add((c.endElement, c.endConnector))
            found.add((c.startElement, c.startConnector))
        for element in system.elements:
            if isinstance(element, System):
                connected_inputs(element, found)
        return found

    def fixed(system, connectors=None):
        pairs = get_connections(system, connectors)
        if connectors is not None:  # a recursive call for a subsystem: filtered by the caller
            return pairs
        found = connected_inputs(system, set())
        return [(a, b) for a, b in pairs
                if isinstance(b.parent, System) or (b.parent.name, b.name) in found]

    return fixed


def run_fmpy_ssp(ssp: Path | str, step: float, stop_time: float,
                 variables: list[str]) -> np.ndarray:
    """Run ``ssp`` with fmpy's SSP runner (``fmpy.ssp.simulate.simulate_ssp``).

    Three things of fmpy 0.3.x are worked around here, none in the .ssp:

    * simulate_ssp applies only an explicit ``parameter_set`` (not the components'
      ParameterBindings), and would read a Boolean from its string as true unless it is 0:
      the bindings are passed as one typed parameter set read from the .ssp's ssd;
    * it feeds an unconnected input from the previous input's source (:func:`_connected_only`);
    * it labels each row with the time before the step; here rows carry the time after it,
      and the extra step its accumulating clock may take is dropped.
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    import fmpy.ssp.simulation as fmpy_ssp_simulation

    n = _steps(stop_time, step)
    parameters = [Parameter(name=f"{component}.{name}", value=value)
                  for component, values in ssp_parameters(ssp).items()
                  for name, value in values.items()]
    original = fmpy_ssp_simulation.get_connections
    fmpy_ssp_simulation.get_connections = _connected_only(original)
    try:
        result = simulate_ssp(str(ssp), stop_time=stop_time, step_size=step,
                              parameter_set=ParameterSet(name="bindings", parameters=parameters))
    finally:
        fmpy_ssp_simulation.get_connections = original
    if len(result) < n:
        raise RuntimeError(f"fmpy.ssp ran {len(result)} steps, expected {n}")
    # t += h accumulates: it may take one step more than n (stop_time - 1 ulp < stop_time)
    result = result[:n]
    missing = [name for name in variables if name not in result.dtype.names]
    if missing:
        raise KeyError(f"fmpy.ssp: no connector {', '.join(missing)} (only connectors are recorded)")
    return _table([(k + 1) * step for k in range(n)], {name: result[name] for name in variables})


# ---------------------------------------------------------------------------- dispatch
def run_master(master: str, ssp: Path | str, step: float, stop_time: float,
               variables: list[str], **options) -> np.ndarray:
    """One of :data:`MASTERS` by name."""
    runners = {"libcosim": run_libcosim, "ecospy": run_ecospy, "ecos-cli": run_ecos_cli,
               "fmpy.ssp": run_fmpy_ssp}
    if master not in runners:
        raise ValueError(f"master = {master!r}; known: {', '.join(MASTERS)}")
    return runners[master](ssp, step, stop_time, variables, **options)


def run_isolated(master: str, ssp: Path | str, step: float, stop_time: float,
                 variables: list[str], timeout: float = 900.0, **options) -> np.ndarray:
    """:func:`run_master` in a fresh Python process (``python -m orchestration.export.masters``).

    libcosim, ecos and pythonfmu each bring native code and threads into the process; two of
    them (or two masters) in one process have been seen to corrupt the heap at interpreter
    exit. One master per process keeps a test run, or a script, safe from that.
    """
    with tempfile.TemporaryDirectory(prefix="timoshenko_interop_") as folder:
        out = Path(folder) / "result.npy"
        command = [sys.executable, "-m", "orchestration.export.masters", master, str(Path(ssp).resolve()),
                   "--step", repr(step), "--stop-time", repr(stop_time), "--out", str(out)]
        for name in variables:
            command += ["--variable", name]
        for key, value in options.items():
            command += ["--option", f"{key}={value}"]
        completed = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                                   cwd=Path(__file__).resolve().parents[2])
        if completed.returncode != 0 or not out.is_file():
            raise RuntimeError(f"{master} failed (exit {completed.returncode}):\n"
                               f"$ {shlex.join(command)}\n{completed.stdout[-3000:]}\n"
                               f"{completed.stderr[-5000:]}")
        return np.load(out)


def project_reference(ssp: Path | str, step: float, stop_time: float, variables: list[str],
                      ordering: str = "jacobi", initial_exchange: str | None = None,
                      replace: dict | None = None,
                      parameters: dict[str, dict] | None = None) -> np.ndarray:
    """The project's own master on the same .ssp: ``variables`` at t_1..t_N, like the
    ``run_*`` functions (``initial_exchange``: see :data:`INITIAL_EXCHANGE`; ``replace``:
    component -> FMU path; ``parameters``: component -> {name: value} overrides)."""
    from ..api import replace_components
    from ..master.simulation import simulate
    from ..system.ssp import opened_system

    options = {} if initial_exchange is None else {"initial_exchange": initial_exchange}
    with opened_system(ssp) as read:  # its extraction removed after the run
        result = simulate(replace_components(read, replace), stop_time=stop_time, step=step,
                          algorithm=ordering, output_interval=step, parameters=parameters,
                          record=[glob.escape(v) for v in variables], **options)
    signals = result.signals[1:]
    return _table(signals["time"], {name: signals[name] for name in variables})


def main(argv: list[str] | None = None) -> int:
    """``python -m orchestration.export.masters MASTER SSP --step H --stop-time T --variable ... --out
    FILE.npy``: one run of a third-party master (see :func:`run_isolated`)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m orchestration.export.masters",
                                     description="Run an .ssp in a third-party FMI master.")
    parser.add_argument("master", choices=MASTERS)
    parser.add_argument("ssp", type=Path)
    parser.add_argument("--step", type=float, required=True)
    parser.add_argument("--stop-time", type=float, required=True)
    parser.add_argument("--variable", action="append", required=True, metavar="COMPONENT.VARIABLE")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--out", type=Path, required=True, help="result file (.npy)")
    args = parser.parse_args(argv)
    options = dict(item.split("=", 1) for item in args.option)
    global _CHILD
    _CHILD = True
    table = run_master(args.master, args.ssp, args.step, args.stop_time, args.variable, **options)
    partial = args.out.with_name(args.out.name + ".partial.npy")
    np.save(partial, table)
    partial.replace(args.out)
    # The run is complete and saved. The teardown of libcosim/ecos (their worker threads, the
    # FMU libraries they unload) together with pythonfmu's embedded use of this interpreter has
    # been seen to corrupt the heap at exit ("corrupted double-linked list", SIGABRT); it cannot
    # change the result, so the process ends here without it.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


__all__ += ["run_isolated", "main"]

if __name__ == "__main__":
    sys.exit(main())
