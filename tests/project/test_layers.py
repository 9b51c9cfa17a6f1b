"""The house of fmus/ and orchestration/: no circle of imports, every import down the floors
stated here, and the heavy or optional third-party packages loaded only when used.

The imports are read from the source (tests/support/import_graph.py: module-level and function-level
imports, relative ones resolved, ``from X import name`` where name is a submodule, the names a
lazy package serves); ``python tests/support/import_graph.py [ROOT]`` prints the circles and the longest
chain of a tree.
"""

from __future__ import annotations

import pytest

from import_graph import ROOT, ImportGraph

#: the floors, bottom to top: a module imports only modules of its floor or of floors below
#: (and none in a circle). A module is on the floor of its most specific pattern ("X": the
#: module or package X itself, "X.*": every module under it).
FLOORS = {
    # files whole or not at all, the lock of an output folder, archives opened within limits;
    # the blocks' build writes its FMUs through them too
    "files": ["orchestration.files", "orchestration.files.*"],
    # the blocks: physics cores, FMI adapters, their builds and native twins
    "blocks": ["fmus", "fmus.*"],
    # the system description: its model, SSP, model descriptions, built-in systems, checks
    "system": ["orchestration.system", "orchestration.system.*"],
    # one FMU in this process: loading and calling it, pythonfmu's modules, the cache
    "fmi": ["orchestration.fmi", "orchestration.fmi.*"],
    # a run's files, its label and its metrics
    "results": ["orchestration.results", "orchestration.results.*"],
    # one run: the algorithms, the executors, recording, envelope, limits, time grid
    "master": ["orchestration.master", "orchestration.master.*"],
    # the figures of a run or of a comparison (drawn with matplotlib)
    "figures": ["orchestration.figures.*"],
    # a run as a script asks for it
    "api": ["orchestration.api"],
    # what runs a system elsewhere: other masters and hosts, the container FMU
    "export": ["orchestration.export", "orchestration.export.*"],
    # many runs: the SPEC, its points, the pool, the results table, the sweep's figures
    "sweep": ["orchestration.sweep", "orchestration.sweep.*"],
    # the command line: the parser and its subcommands
    "commands": ["orchestration.cli", "orchestration.cli.*", "orchestration.figures.__main__"],
    # the public faces: the Python API's package and the figures' names served on first use
    "faces": ["orchestration", "orchestration.figures"],
}

#: third-party packages that only a module listed here imports, and only inside a function or
#: in a module that nothing below the command line and the API loads at its top: the command
#: line's parser and ``import orchestration`` never load them (matplotlib takes ~0.3 s; dask and
#: fmu-manipulation-toolbox are optional extras)
LAZY_IMPORTS = {
    "matplotlib": ["orchestration.figures.*", "orchestration.sweep.figures"],
    "mpl_toolkits": ["orchestration.figures.*"],
    "dask": ["orchestration.sweep.runners"],
    "fmu_manipulation_toolbox": ["orchestration.export.container"],
}
#: what a user loads first: the command line's module and the Python API's package
ENTRY_POINTS = ("orchestration.cli.main", "orchestration")


def _matches(module: str, pattern: str) -> bool:
    if pattern.endswith(".*"):
        return module.startswith(pattern[:-1])
    return module == pattern


def floor_of(module: str) -> str:
    """The floor of ``module``: that of its most specific pattern in :data:`FLOORS`."""
    found = [(len(p), floor) for floor, patterns in FLOORS.items() for p in patterns
             if _matches(module, p)]
    if not found:
        raise AssertionError(f"{module} is on no floor of FLOORS: add it where it belongs")
    return max(found)[1]


@pytest.fixture(scope="module")
def graph() -> ImportGraph:
    return ImportGraph(ROOT)


def test_the_walk_finds_the_kinds_of_import_it_must(graph):
    # independent expectations, read off the source: a function-level relative import, a
    # submodule imported by "from package import name", a module-level absolute one
    found = {(i.source, i.target, i.lazy) for i in graph.imports}
    assert ("orchestration.fmi.block", "orchestration.fmi.fmi3_block", True) in found  # load_block
    assert ("orchestration.system.checks", "orchestration.system.fmi3_description", False) in found
    assert ("fmus.build", "orchestration.files.atomic", True) in found
    # a name served by a lazy package resolves to the module that defines it
    assert ("orchestration.api", "orchestration.figures.runs", True) in found
    assert ("orchestration.sweep.session", "orchestration.sweep.figures", True) in found
    assert len(graph.modules) > 90 and "orchestration.master.stepping" in graph.modules


def test_no_circle_of_imports(graph):
    circles = graph.cycles()
    assert not circles, "import circles (module-level and function-level imports):\n" + \
        "\n".join(" -> ".join(circle) for circle in circles)


def test_no_two_rooms_import_each_other(graph):
    # the rooms (orchestration's packages and top-level modules, fmus/ as one) form floors too:
    # no package imports from one that imports from it, even through others
    floors = graph.room_floors()
    assert floors is not None, {room: sorted(targets) for room, targets in graph.room_edges.items()}
    assert floors["orchestration.files"] == 1 and floors["orchestration.cli"] > floors["orchestration.api"]


def test_every_module_is_on_a_floor(graph):
    assert all(floor_of(m) in FLOORS for m in graph.modules)
    assert floor_of("orchestration.figures.common") == "figures"
    assert floor_of("orchestration.cli.figures") == "commands"
    assert floor_of("orchestration.figures") == "faces"
    assert floor_of("orchestration.system.ssp") == "system"
    assert floor_of("orchestration.master.stepping") == "master"


def test_every_import_goes_down_the_floors(graph):
    rank = {floor: index for index, floor in enumerate(FLOORS)}
    upward = sorted({f"{i.source} ({floor_of(i.source)}) imports {i.target} "
                     f"({floor_of(i.target)}) at line {i.line}" + (" (lazily)" if i.lazy else "")
                     for i in graph.imports
                     if rank[floor_of(i.target)] > rank[floor_of(i.source)]})
    assert not upward, "imports running back up the floors:\n" + "\n".join(upward)


def test_heavy_and_optional_packages_are_imported_only_where_listed(graph):
    misplaced = [f"{t.source} imports {t.name} at line {t.line}" for t in graph.third_party
                 if t.name.split(".")[0] in LAZY_IMPORTS
                 and not any(_matches(t.source, p) for p in LAZY_IMPORTS[t.name.split(".")[0]])]
    assert not misplaced, "\n".join(misplaced)


@pytest.mark.parametrize("entry", ENTRY_POINTS)
def test_the_entry_points_load_no_heavy_or_optional_package(graph, entry):
    loaded = graph.closure(entry)
    eager = [f"{t.source} imports {t.name} at line {t.line} (loaded by {entry})"
             for t in graph.third_party
             if t.source in loaded and not t.lazy and t.name.split(".")[0] in LAZY_IMPORTS]
    assert not eager, "\n".join(eager)
    assert "orchestration.files.atomic" in graph.closure("orchestration")  # the closure follows imports


def test_the_walk_finds_a_circle_and_an_upward_import(tmp_path):
    # a tree of our own with a function-level circle and a system module importing the API
    package = tmp_path / "orchestration"
    (package / "system").mkdir(parents=True)
    (tmp_path / "fmus").mkdir()
    (tmp_path / "fmus" / "__init__.py").write_text("")
    (package / "__init__.py").write_text("from .api import run\n")
    (package / "api.py").write_text("from .system.ssp import read\n\ndef run():\n    pass\n")
    (package / "system" / "__init__.py").write_text("")
    (package / "system" / "ssp.py").write_text("def read():\n    from .. import api\n")
    graph = ImportGraph(tmp_path)
    assert graph.cycles() == [["orchestration.api", "orchestration.system.ssp", "orchestration.api"]]
    rank = {floor: index for index, floor in enumerate(FLOORS)}
    assert any(rank[floor_of(i.target)] > rank[floor_of(i.source)] for i in graph.imports)
