"""The late-block check: a block whose outputs depend on its inputs by its model description
but do not change when its inputs change before the step.

A direct-feedthrough output y(t_k) = f(x(t_k), u(t_k)) must be computed from the inputs u set at
t_k when it is read (direct feedthrough). A block that computes it only in ``fmi2DoStep`` (a plain
pythonfmu ``Fmi2Slave`` does) gives at t_k what it computed from the inputs of t_{k-1}: every
block that reads it, in the master's dependency order, gets it one communication step late, and
nothing fails. Its model description cannot say so: pythonfmu lists no ``dependencies``, which
in FMI 2.0 means "all inputs".

:func:`warn_late_blocks` probes each block once a run, after initialization and before the
first exchange: it reads the outputs that feed another block and depend on Real inputs, moves
those inputs (each by its own amount, at a few sizes and both signs, inside their declared
min/max) and reads the outputs again, then sets the inputs back to the values it read. A block
whose outputs changed at none of the moves is late: one :class:`LateOutputsWarning` names it,
what it means and the fix. A block computes its outputs from its inputs and state, so setting
the inputs back leaves it as it was (the runs of the project's blocks and their C twins are bit
for bit the runs without the probe); a block that refuses a call of the probe is not warned
about. Only the outputs that feed another block are probed: a lag puts those a step behind in
the loop, while a recorded diagnostic may not depend on the inputs at the start (the arm's
boundary power is 0 at rest, whatever the torques). An output that does not depend on the
inputs in the start state (a law saturated there) looks late too: the warning says how to
declare that.

The probe uses what the master uses of a block (``orchestration.fmi.block.Block``: its model
description; ``stepping.Batch``: the exchange's get and set calls of Real values, which fail on
an error status or a non-finite output), so it follows the master to other FMI versions.
"""

from __future__ import annotations

import math
import warnings

from .algorithms import output_dependencies
from .stepping import Batch

#: the sizes of the probe's moves, in units of each input's scale (its magnitude, its declared
#: nominal, at least 1): small first, then large enough to leave a dead band (an actuator's
#: backlash) whose width is the input's scale or ten times it
MOVES = (1e-3, 1.0, 10.0)

#: the most outputs a warning names before "..."
_NAMED = 4


class LateOutputsWarning(UserWarning):
    """A block's outputs declared to depend on its inputs did not follow them: they lag one
    communication step (the message names the block and the fix)."""


def warn_late_blocks(blocks: dict, connections) -> list[str]:
    """Probe every block of ``blocks`` (component -> Block, instantiated and initialized) on
    its outputs that ``connections`` (the system's) feed into another block: one
    LateOutputsWarning per late block; returns their names."""
    fed = {(c.start_element, c.start_connector) for c in connections}
    late = []
    for name, block in blocks.items():
        outputs = late_outputs(block, {output for component, output in fed if component == name})
        if outputs:
            late.append(name)
            warnings.warn(_message(block, outputs), LateOutputsWarning, stacklevel=2)
    return late


def late_outputs(block, connected=None) -> list[str]:
    """The Real outputs of ``block`` (those in ``connected`` only, if given) that depend on Real
    inputs by its model description, when none of them changed at any move of those inputs;
    else (or when the block refused a call of the probe) []."""
    dependent = {output: inputs for output, inputs in _dependent_outputs(block).items()
                 if connected is None or output in connected}
    if not dependent:
        return []
    inputs = sorted({name for deps in dependent.values() for name in deps})
    outputs = list(dependent)
    # the master's own calls (stepping.Batch: fmi2GetReal/fmi2SetReal on value slots)
    read_inputs = Batch(block, "get", inputs, range(len(inputs)))
    read_outputs = Batch(block, "get", outputs, range(len(outputs)))
    set_inputs = Batch(block, "set", inputs, range(len(inputs)))
    start, before = [0.0] * len(inputs), [0.0] * len(outputs)
    try:
        read_inputs.call(start, 0)
        read_outputs.call(before, 0)
    except Exception:  # it cannot say (a failing call, a non-finite value): nothing to judge
        return []
    variables = [block.variables[name] for name in inputs]
    after = [0.0] * len(outputs)
    changed = False
    try:
        for size in MOVES:
            for sign in (1.0, -1.0):
                set_inputs.call(_moved(start, variables, sign * size), 0)
                read_outputs.call(after, 0)
                if after != before:
                    changed = True
                    break
            if changed:
                break
    except Exception:  # it refused a move: leave it alone
        changed = True
    finally:
        try:
            set_inputs.call(start, 0)
        except Exception:
            pass
    return [] if changed else outputs


#: id of a model description -> (it, its _dependent_outputs): a function of the model
#: description alone, which is one object while its FMU file is unchanged
#: (descriptions.read_description)
_DEPENDENT: dict[int, tuple] = {}
_DEPENDENT_KEPT = 64


def _dependent_outputs(block) -> dict[str, list[str]]:
    """Real output -> the Real inputs it depends on directly (``algorithm.output_dependencies``:
    all inputs where the model description lists no dependencies), for the outputs that have
    any; worked out once per model description."""
    known = _DEPENDENT.get(id(block.md))
    if known is not None and known[0] is block.md:
        return known[1]
    variables = block.variables
    result = {}
    for output, inputs in output_dependencies(block.md).items():
        if variables[output].type != "Real":
            continue
        real = sorted(n for n in inputs if variables[n].type == "Real")
        if real:
            result[output] = real
    _DEPENDENT[id(block.md)] = (block.md, result)  # kept: its id is not reused meanwhile
    while len(_DEPENDENT) > _DEPENDENT_KEPT:
        _DEPENDENT.pop(next(iter(_DEPENDENT)))
    return result


def _moved(values: list[float], variables: list, size: float) -> list[float]:
    """``values`` each moved by ``size`` times its scale and its own weight (distinct, so no
    law's terms cancel), kept inside the variable's declared min/max (moved the other way
    where the first way leaves it)."""
    moved = []
    for i, (value, variable) in enumerate(zip(values, variables)):
        delta = size * _scale(value, variable) * (1.0 + 0.5 * ((0.618034 * (i + 1)) % 1.0))
        low, high = _bound(variable.min, -math.inf), _bound(variable.max, math.inf)
        candidate = value + delta
        if not low <= candidate <= high:
            candidate = value - delta
        if not low <= candidate <= high:
            candidate = value  # no room either way: this one stays
        moved.append(candidate)
    return moved


def _scale(value: float, variable) -> float:
    nominal = _bound(getattr(variable, "nominal", None), 1.0)
    return max(abs(value), abs(nominal), 1.0)


def _bound(text, default: float) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        return default
    return value if not math.isnan(value) else default


def _message(block, outputs: list[str]) -> str:
    md = block.md
    undeclared = all(unknown.dependencies is None for unknown in md.outputs
                     if unknown.variable.name in outputs)
    named = ", ".join(outputs[:_NAMED]) + (", ..." if len(outputs) > _NAMED else "")
    declared = ("FMI 2.0's default where its model description lists no dependencies"
                if undeclared else "as its model description declares")
    return (f"block {block.name!r} ({md.coSimulation.modelIdentifier}, {block.path}) is one "
            f"step late: its outputs {named} depend on its inputs ({declared}) but did not "
            "change when its inputs changed before the step, so it computes them only in "
            "fmi2DoStep and every block that reads them gets the previous step's values "
            "(at the start time its start values). Fix: compute the outputs from the inputs "
            "when they are read (the project's adapter does: `timoshenko-cosim new ROLE NAME`, "
            "docs/your-own-controller.md 'Your own controller'); if they do not depend on the inputs, declare "
            "dependencies=\"\" for them in <ModelStructure><Outputs>")
