"""The block registry: every FMU the project builds, by model identifier (docs/extending.md "A
block").

One line per block: the package that holds its physics core and FMI adapter, the adapter class
and the block's role. :mod:`fmus.build` builds what is listed here, and the tests list the FMUs
from here. The orchestration does not read this module (it knows a block only by its FMU's model
description): a built-in system (orchestration/system/builtin.py) names its components' model
identifiers, the FMU files ``<identifier>.fmu`` that ``timoshenko-cosim build`` writes, and
tests/system/test_systems.py checks that each one is a block listed here, in its role. Plain data.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Block:
    """How one FMU is built, and what it is.

    package  its folder: a subpackage of ``fmus`` by name, or a path to a package elsewhere
    adapter  the FMI adapter class in ``<package>/fmu.py``
    role     the name of the component it is in the built-in systems
    """

    package: str
    adapter: str
    role: str


#: model identifier -> block, for every FMU that ``timoshenko-cosim build`` builds
BLOCKS: dict[str, Block] = {
    "TimoshenkoArm": Block("plant", "TimoshenkoArmSlave", "plant"),
    "FaultyActuator": Block("actuator", "FaultyActuatorSlave", "actuator"),
    "AdaptiveFTC": Block("controller", "AdaptiveFTCSlave", "controller"),
    "BaselineController": Block("controller", "BaselineControllerSlave", "controller"),
}


def identifiers(role: str | None = None) -> tuple[str, ...]:
    """The model identifiers of the registry's blocks (of ``role`` only, if given), in its order."""
    return tuple(name for name, block in BLOCKS.items() if role in (None, block.role))
