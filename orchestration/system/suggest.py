"""'Did you mean ...?' for a name that is not one of the valid ones, and the valid ones.

Used wherever a name given by the user is looked up (a system, a component, a parameter, an FMU
model identifier, a metric), so that every such error names the close matches and the list::

    unknown system 'papr'; did you mean 'paper'? known: paper, baseline, free
"""

from __future__ import annotations

import difflib


def suggestion(name: str, valid) -> str:
    """"did you mean 'a' or 'b'? " for the valid names close to ``name`` (difflib), else ""."""
    close = difflib.get_close_matches(str(name), [str(v) for v in valid], n=3)
    return f"did you mean {' or '.join(repr(c) for c in close)}? " if close else ""


def listing(valid, sort: bool = True) -> str:
    """The valid names, comma-separated ("none" when there are none)."""
    names = [str(v) for v in valid]
    return ", ".join(sorted(names) if sort else names) or "none"


def unknown(name: str, valid, kind: str, sort: bool = False) -> str:
    """"unknown <kind> 'x'; did you mean 'y'? known: ..." (the valid names in their order,
    or sorted)."""
    return f"unknown {kind} {str(name)!r}; {suggestion(name, valid)}known: {listing(valid, sort)}"
