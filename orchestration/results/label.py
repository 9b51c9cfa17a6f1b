"""What ran: one label per run, the system and the overrides as they were given.

    paper (--set actuator.tip_force_effectiveness=0.1 --step 0.0005)

The label names the system (a built-in name, a system file as given, or a SystemDescription's
name) and, in parentheses, the command-line options that change what ran: every ``--set``,
``--replace`` and ``--map`` entry in the order given, and ``--stop-time``, ``--step``,
``--ordering``, ``--extrapolation``, ``--corrections`` and ``--tolerance`` (with
``--max-halvings``) where they differ from the defaults (the system's own stop time, 1 ms,
gauss-seidel, 0: hold, 0: no corrector pass, fixed steps), with ``--blocks`` first where not python
(``paper (--blocks native)``).
Recording intervals, the stepping executor and the envelope are left out: they do not change
the trajectory. It is the title prefix of a run's figures, the ``run`` field of
its ``metrics.json`` and the start of the description of its recorded system.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..system.defaults import (ALGORITHM as DEFAULT_ALGORITHM, BLOCK_SET as DEFAULT_BLOCK_SET,
                               CORRECTIONS as DEFAULT_CORRECTIONS,
                               HALVINGS as DEFAULT_HALVINGS,
                               EXTRAPOLATION as DEFAULT_EXTRAPOLATION)
from ..system.overrides import parse_value


def value_literal(value) -> str:
    """A value as ``--set`` would be written for it (the inverse of overrides.parse_value): booleans
    as true/false, reals at repr precision (they round-trip exactly)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(float(value)) if isinstance(value, float) else str(value)  # numpy's too


def assignment_texts(assignments: dict | list | None) -> list[str]:
    """``{"comp.name": value}`` or ``["comp.name=value", ...]`` -> ``["comp.name=value", ...]``:
    list entries as given (stripped), dict entries written as the command line would."""
    if not assignments:
        return []
    if isinstance(assignments, dict):
        return [f"{key}={value_literal(value)}" for key, value in assignments.items()]
    return [str(text).strip() for text in assignments]


def _as_dict(texts: list[str], parse=str) -> dict:
    return {key: parse(value) for key, _, value in (t.partition("=") for t in texts)}


@dataclass(frozen=True)
class RunLabel:
    """What ran (see the module docstring). ``settings``: stop time [s] (None: the system's
    own), step [s], ordering and block set of the run; ``options``: those of them that are not
    the default, as (command-line option, value); ``components``: component -> the model
    identifier of the FMU that ran it (``orchestration.system.block_sets``)."""

    system: str
    set: tuple[str, ...] = ()
    replace: tuple[str, ...] = ()
    map: tuple[str, ...] = ()
    settings: dict = field(default_factory=dict)
    options: tuple[tuple[str, object], ...] = ()
    components: dict = field(default_factory=dict)

    @property
    def text(self) -> str:
        blocks = [f"--blocks {v}" for option, v in self.options if option == "--blocks"]
        given = blocks + [f"{option} {entry}" for option, entries in
                 (("--set", self.set), ("--replace", self.replace), ("--map", self.map))
                 for entry in entries]
        given += [f"{option} {value_literal(value)}" for option, value in self.options
                  if option != "--blocks"]
        return f"{self.system} ({' '.join(given)})" if given else self.system

    def __str__(self) -> str:
        return self.text

    def record(self) -> dict:
        """The ``run`` field of metrics.json: the label and what it says, as data."""
        return {"label": self.text, "system": self.system,
                "overrides": {"set": _as_dict(list(self.set), parse_value),
                              "replace": _as_dict(list(self.replace)),
                              "map": _as_dict(list(self.map))},
                "settings": dict(self.settings), "components": dict(self.components)}

    def describe(self, description: str) -> str:
        """The description of the run's recorded system: the label, then the system's own."""
        return f"{self.text}: {description}" if description else self.text


def run_label(system: str, run_options=None, *, set=None, replace=None, map=None,
              stop_time: float | None = None, system_stop_time: float | None = None,
              step: float | None = None, default_step: float,
              algorithm: str = DEFAULT_ALGORITHM, blocks: str = DEFAULT_BLOCK_SET,
              components: dict | None = None, ordering: str | None = None,
              extrapolation: int = DEFAULT_EXTRAPOLATION,
              corrections: int = DEFAULT_CORRECTIONS, tolerance: tuple[str, ...] | None = None,
              max_halvings: int = DEFAULT_HALVINGS) -> RunLabel:
    """The label of a run of ``system`` (its name as given) with these arguments of
    ``simulate_system``: ``run_options`` (the run's ``orchestration.master.options.RunOptions``,
    its step the one that ran) gives stop_time, step, algorithm, extrapolation, corrections and
    blocks, else
    the keywords
    do (``ordering``: ``algorithm``'s former name); ``system_stop_time``: the system's own stop
    time [s]; ``components``: component -> model identifier of what ran. The label keeps the
    option's command-line name ``--ordering`` and the setting ``ordering`` (what readers of
    metrics.json find)."""
    if run_options is not None:
        stop_time, step = run_options.stop_time, run_options.step
        algorithm, blocks = run_options.algorithm, run_options.blocks
        extrapolation = run_options.extrapolation
        corrections = run_options.corrections
        tolerance, max_halvings = run_options.tolerance, run_options.max_halvings
    elif ordering is not None:
        algorithm = ordering
    if step is None:
        raise TypeError("run_label() needs the step that ran (step= or run_options.step)")
    options = [("--blocks", blocks)] if blocks != DEFAULT_BLOCK_SET else []
    if stop_time is not None and stop_time != system_stop_time:
        options.append(("--stop-time", float(stop_time)))
    if step != default_step:
        options.append(("--step", float(step)))
    if algorithm != DEFAULT_ALGORITHM:
        options.append(("--ordering", algorithm))
    if extrapolation != DEFAULT_EXTRAPOLATION:  # it changes the trajectory
        options.append(("--extrapolation", extrapolation))
    if corrections != DEFAULT_CORRECTIONS:
        options.append(("--corrections", corrections))
    entries = list(tolerance or ())  # RunOptions holds them as the command line writes them
    options += [("--tolerance", entry) for entry in entries]
    if entries and max_halvings != DEFAULT_HALVINGS:
        options.append(("--max-halvings", max_halvings))
    settings = {"stop_time_s": system_stop_time if stop_time is None else float(stop_time),
                "step_s": float(step), "ordering": algorithm, "blocks": blocks}
    if extrapolation != DEFAULT_EXTRAPOLATION:  # metrics.json of a default run as it was
        settings["extrapolation"] = extrapolation
    if corrections != DEFAULT_CORRECTIONS:
        settings["corrections"] = corrections
    if entries:
        settings["tolerance"] = entries
        settings["max_halvings"] = max_halvings
    return RunLabel(str(system), tuple(assignment_texts(set)), tuple(assignment_texts(replace)),
                    tuple(assignment_texts(map)), settings, tuple(options), dict(components or {}))


def comparison_title(labels: dict[str, RunLabel]) -> str:
    """The comparison figure's title: each side and what ran on it."""
    sides = [f"{side} = {label}" for side, label in labels.items()]
    joined = " vs ".join(sides)
    return "comparison: " + (joined if len(joined) <= 90 else "\nvs ".join(sides))


__all__ = ["RunLabel", "assignment_texts", "comparison_title", "run_label", "value_literal"]
