"""The import graph of the project's packages (fmus/, orchestration/), read from the source with
``ast``: which module imports which, at module level or inside a function (a lazy import).

Rules (tests/project/test_layers.py states the layers it must keep):

* every ``import`` and ``from ... import`` anywhere in a module counts, relative ones resolved
  against the module's package; an import inside a function (or lambda) is *lazy*;
* ``import a.b.c`` is an import of the deepest project module it names; ``from P import name``
  is an import of ``P.name`` when that is a module, else of ``P``;
* a package whose ``__init__`` serves names on first use (a module-level ``__getattr__``, as
  ``orchestration.figures`` does) is resolved through: ``from P import name`` is an import of
  the module of ``P`` that defines ``name`` (a ``def``, ``class`` or assignment at its top
  level), and the package itself lazily imports every project module that a string of its
  ``__init__`` names (".common", "..sweep.figures": what ``importlib.import_module`` loads);
* the implicit import of a module's parent packages is not counted (every module of a package
  would otherwise import everything its ``__init__`` imports).

``python tests/support/import_graph.py [ROOT]`` prints the modules, the circles and the longest chain
of imports of the tree at ROOT (default: this checkout), e.g. of an older worktree.
"""

from __future__ import annotations

import ast
import functools
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("fmus", "orchestration")
_FUNCTIONS = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)


@dataclass(frozen=True)
class Import:
    """``source`` imports ``target`` (project modules) at ``line``; ``lazy``: inside a function."""

    source: str
    target: str
    line: int
    lazy: bool


@dataclass(frozen=True)
class ThirdParty:
    """``source`` imports the third-party (or standard) module ``name`` at ``line``."""

    source: str
    name: str
    line: int
    lazy: bool


class ImportGraph:
    """The modules of ``PACKAGES`` under ``root`` and their imports (see the module's rules)."""

    def __init__(self, root: Path = ROOT):
        self.root = Path(root)
        self.paths: dict[str, Path] = {}
        self.packages: set[str] = set()
        for package in PACKAGES:
            for path in sorted((self.root / package).rglob("*.py")):
                parts = list(path.relative_to(self.root).with_suffix("").parts)
                if parts[-1] == "__init__":
                    parts.pop()
                    self.packages.add(".".join(parts))
                self.paths[".".join(parts)] = path
        self.trees = {name: ast.parse(path.read_text(), str(path))
                      for name, path in self.paths.items()}
        self.imports: list[Import] = []
        self.third_party: list[ThirdParty] = []
        for name, tree in self.trees.items():
            self._walk(name, tree, lazy=False)
            if self._is_lazy_package(name):
                self.imports += [Import(name, target, line, True)
                                 for target, line in self._named_modules(name)]

    @property
    def modules(self) -> list[str]:
        return sorted(self.paths)

    @functools.cached_property
    def edges(self) -> dict[str, set[str]]:
        """module -> the project modules it imports (module level or lazily)."""
        edges = {name: set() for name in self.paths}
        for found in self.imports:
            if found.source != found.target:
                edges[found.source].add(found.target)
        return edges

    def eager_edges(self) -> dict[str, set[str]]:
        """module -> the project modules it imports at module level (what loading it loads)."""
        edges = {name: set() for name in self.paths}
        for found in self.imports:
            if not found.lazy and found.source != found.target:
                edges[found.source].add(found.target)
        return edges

    # -- reading the imports -------------------------------------------------------------

    def _walk(self, name: str, node: ast.AST, lazy: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                for alias in child.names:
                    self._add(name, alias.name, None, child.lineno, lazy)
            elif isinstance(child, ast.ImportFrom):
                base = self._absolute(name, child.module, child.level)
                for alias in child.names:
                    self._add(name, base, alias.name, child.lineno, lazy)
            self._walk(name, child, lazy or isinstance(child, _FUNCTIONS))

    def _absolute(self, name: str, module: str | None, level: int) -> str:
        """The absolute name of ``from <level dots><module> import``'s module in ``name``."""
        if not level:
            return module or ""
        parts = name.split(".") if name in self.packages else name.split(".")[:-1]
        parts = parts[:len(parts) - (level - 1)]
        return ".".join(parts + ([module] if module else []))

    def _add(self, source: str, module: str, imported: str | None, line: int, lazy: bool):
        if module.split(".")[0] not in PACKAGES:
            self.third_party.append(ThirdParty(source, module, line, lazy))
            return
        target = self._resolve(module, imported)
        if target is not None:
            self.imports.append(Import(source, target, line, lazy))

    def _resolve(self, module: str, imported: str | None) -> str | None:
        if imported is not None:
            if f"{module}.{imported}" in self.paths:
                return f"{module}.{imported}"
            if self._is_lazy_package(module) and imported not in self._top_names(module):
                definers = [m for m in self.modules if m.rpartition(".")[0] == module
                            and imported in self._top_names(m, defined_only=True)]
                if definers:
                    return definers[0]
            return module if module in self.paths else None
        while module and module not in self.paths:  # import a.b.c: the deepest module of ours
            module = module.rpartition(".")[0]
        return module or None

    @functools.cache
    def _top_names(self, name: str, defined_only: bool = False) -> frozenset[str]:
        """The names bound at the top level of module ``name`` (``defined_only``: by a def,
        class or assignment, not by an import)."""
        names = set()
        for node in self.trees[name].body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names |= {t.id for t in targets if isinstance(t, ast.Name)}
            elif isinstance(node, (ast.Import, ast.ImportFrom)) and not defined_only:
                names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        return frozenset(names)

    def _is_lazy_package(self, name: str) -> bool:
        return name in self.packages and "__getattr__" in self._top_names(name, defined_only=True)

    def _named_modules(self, package: str):
        """(module, line) for every string in ``package``'s __init__ that names a project
        module relative to it (".common", "..metrics")."""
        for node in ast.walk(self.trees[package]):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                    and node.value.startswith(".") and node.value.strip(".").isidentifier():
                level = len(node.value) - len(node.value.lstrip("."))
                target = self._absolute(package, node.value.lstrip(".") or None, level)
                if target in self.paths:
                    yield target, node.lineno

    # -- what the graph says -------------------------------------------------------------

    def cycles(self) -> list[list[str]]:
        """The circles: each strongly connected group of modules (Tarjan's algorithm), given
        as one chain of imports through it that returns to its start."""
        index, low, stack, on_stack, groups = {}, {}, [], set(), []

        def visit(module):
            index[module] = low[module] = len(index)
            stack.append(module)
            on_stack.add(module)
            for target in sorted(self.edges[module]):
                if target not in index:
                    visit(target)
                    low[module] = min(low[module], low[target])
                elif target in on_stack:
                    low[module] = min(low[module], index[target])
            if low[module] == index[module]:
                group = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    group.append(member)
                    if member == module:
                        break
                if len(group) > 1:
                    groups.append(sorted(group))

        limit = sys.getrecursionlimit()
        sys.setrecursionlimit(max(limit, 10 * len(self.paths)))
        try:
            for module in self.modules:
                if module not in index:
                    visit(module)
        finally:
            sys.setrecursionlimit(limit)
        return [self._circle(group) for group in sorted(groups)]

    def _circle(self, group: list[str]) -> list[str]:
        """A shortest chain of imports inside ``group`` from its first module back to it."""
        start, members = group[0], set(group)
        paths, frontier = {start: [start]}, [start]
        while frontier:
            following = []
            for module in frontier:
                for target in sorted(self.edges[module] & members):
                    if target == start:
                        return paths[module] + [start]
                    if target not in paths:
                        paths[target] = paths[module] + [target]
                        following.append(target)
            frontier = following
        raise AssertionError(f"no circle through {start}")  # a group of Tarjan's has one

    def longest_chain(self, eager_only: bool = False) -> list[str]:
        """The longest chain of imports (the number of floors of the house); only for a graph
        without circles."""
        edges = self.eager_edges() if eager_only else self.edges

        @functools.cache
        def chain(module: str) -> tuple[str, ...]:
            below = [chain(target) for target in sorted(edges[module])]
            return (module, *max(below, key=len, default=()))

        return list(max((chain(m) for m in self.modules), key=len))

    # -- the rooms: orchestration's packages and top-level modules, fmus/ as one ----------

    def room_of(self, module: str) -> str:
        """The room of ``module``: ``fmus`` for the blocks, else the package (or top-level
        module) of orchestration it belongs to; a lazy package's ``__init__`` (a face that
        serves names of modules above it) and ``__main__`` modules (entry points) are rooms of
        their own."""
        parts = module.split(".")
        if parts[0] == "fmus":
            return "fmus"
        if parts[-1] == "__main__":
            return module
        if self._is_lazy_package(module) and module != parts[0]:
            return module + " (face)"
        return ".".join(parts[:2])

    @functools.cached_property
    def room_edges(self) -> dict[str, set[str]]:
        """room -> the rooms it imports from (module level or lazily)."""
        edges = {self.room_of(m): set() for m in self.modules}
        for found in self.imports:
            source, target = self.room_of(found.source), self.room_of(found.target)
            if source != target:
                edges[source].add(target)
        return edges

    def room_floors(self) -> dict[str, int] | None:
        """room -> its floor (1: imports no other room; else one above the highest room it
        imports), or None where rooms import each other in a circle."""
        floors: dict[str, int] = {}
        visiting: set[str] = set()

        def floor(room: str) -> int | None:
            if room in floors:
                return floors[room]
            if room in visiting:
                return None
            visiting.add(room)
            below = [floor(target) for target in self.room_edges[room]]
            visiting.discard(room)
            if any(f is None for f in below):
                return None
            floors[room] = 1 + max(below, default=0)
            return floors[room]

        return floors if all(floor(room) is not None for room in self.room_edges) else None

    def closure(self, start: str, eager_only: bool = True) -> set[str]:
        """The project modules that importing ``start`` loads (``eager_only``: its module-level
        imports and theirs), ``start`` included."""
        edges = self.eager_edges() if eager_only else self.edges
        seen, todo = {start}, [start]
        while todo:
            for target in edges[todo.pop()] - seen:
                seen.add(target)
                todo.append(target)
        return seen


def main(argv: list[str]) -> int:
    graph = ImportGraph(Path(argv[0]) if argv else ROOT)
    print(f"{len(graph.modules)} modules, {len(graph.imports)} imports of project modules")
    circles = graph.cycles()
    for circle in circles:
        print("circle:", " -> ".join(circle))
    if not circles:
        longest, eager = graph.longest_chain(), graph.longest_chain(eager_only=True)
        print(f"longest chain: {len(longest)} modules: " + " -> ".join(longest))
        print(f"longest chain of module-level imports: {len(eager)} modules: " + " -> ".join(eager))
    floors = graph.room_floors()
    if floors is None:
        print(f"{len(graph.room_edges)} rooms, some importing each other in a circle")
    else:
        print(f"{len(floors)} rooms (orchestration's packages and top-level modules, fmus/ as "
              f"one) on {max(floors.values())} floors:")
        for level in range(1, max(floors.values()) + 1):
            print(f"  floor {level}:", ", ".join(sorted(r for r, f in floors.items() if f == level)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
