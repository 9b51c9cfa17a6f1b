"""The lengths of a run on the command line: the times given must be finite and > 0 s, and whole
numbers of steps; those not given follow ``--step`` for the built-in systems."""

from __future__ import annotations

import math
import sys

from ..system.defaults import OUTPUT_INTERVAL, PROFILE_INTERVAL, STEP, STOP_TIME


def refused_lengths(args) -> int | None:
    """Exit status 2 after one error line on stderr for a time of the run that is not finite and
    > 0 s, or not a whole number of steps; else None, with the lengths not given fitted to the
    step (:func:`_fit_to_step`). The first thing a subcommand that runs or writes a system does."""
    problem = _bad_time(args) or _fit_to_step(args)
    if problem:
        print(f"error: {args.command}: {problem}", file=sys.stderr)
        return 2
    return None


def _bad_time(args) -> str | None:
    """The first time option given (--stop-time, --step, --output-interval,
    --profile-interval) that is not a finite time > 0 s, as a message; else None."""
    for option in ("stop_time", "step", "output_interval", "profile_interval"):
        value = getattr(args, option, None)
        if value is not None and not (math.isfinite(value) and value > 0):
            return f"--{option.replace('_', '-')} {value!r}: must be a finite time > 0 s"
    return None


#: the lengths of a run that must be whole numbers of steps, and their defaults (those of
#: ``run`` and ``compare`` with a built-in system follow --step when not given)
_LENGTH_DEFAULTS = {"stop_time": STOP_TIME, "output_interval": OUTPUT_INTERVAL,
                    "profile_interval": PROFILE_INTERVAL}


def _fit_to_step(args) -> str | None:
    """The stop time and the recording intervals on the grid of the step, or a message.

    Those given must be whole numbers of steps: else one message naming each that is not, with
    the values next to it that are, and the steps near --step that divide them all. Those not
    given, for ``run`` and ``compare`` of a built-in system, follow the step: set in ``args`` to
    the whole number of steps nearest their defaults, said once on stderr (not with --quiet).
    The stop time and the profile interval are fitted here for the built-in systems only: they
    start at 0 s and have the arm's profiles, a system file may not (the master checks them
    then); without --step, a built-in system's step is the default one, a system file's is its
    own."""
    from ..system.builtin import BUILTIN
    from ..master.timegrid import divides, nearest_whole_steps, steps_dividing, whole_steps_around

    builtin = args.command == "compare" or str(getattr(args, "system", "")) in BUILTIN
    step = getattr(args, "step", None)
    if step is None and not builtin:
        return None
    given_step = step is not None
    step = STEP if step is None else step
    names = tuple(_LENGTH_DEFAULTS) if builtin else ("output_interval",)
    given = {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}
    follows = args.command in ("run", "compare") and builtin
    off = [name for name, value in given.items() if not divides(value, step)]
    if off:
        option = lambda name: f"--{name.replace('_', '-')}"  # noqa: E731
        step_text = f"--step {step:g} s" + ("" if given_step else " (the default)")
        listed = " and ".join(f"{option(n)} {given[n]:g} s" for n in off)
        nearby = " and ".join(f"{option(n)} " + " or ".join(f"{v:g}" for v in
                                                            whole_steps_around(given[n], step))
                              for n in off)
        steps = steps_dividing(list(given.values()), step)
        alternative = (f", or --step {' or '.join(f'{s:g}' for s in steps)} with "
                       f"{'them' if len(given) > 1 else 'it'}") if steps else ""
        return (f"{step_text} does not divide {listed} (each must be a whole number of "
                f"steps): {nearby} would work with it{alternative}")
    if not follows:
        return None
    moved = {}
    for name in names:
        if name in given:
            continue
        default = _LENGTH_DEFAULTS[name]
        if not divides(default, step):
            moved[name] = (default, nearest_whole_steps(default, step))
            setattr(args, name, moved[name][1])
    if moved and not getattr(args, "quiet", False):
        print(f"note: --step {step:g} s: " + ", ".join(
            f"{name.replace('_', ' ')} {new:g} s (default {old:g} s)"
            for name, (old, new) in moved.items())
            + ", the whole numbers of steps nearest the defaults", file=sys.stderr)
    return None
