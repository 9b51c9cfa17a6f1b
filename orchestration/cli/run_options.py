"""The run options of the command line, made from the fields of
:class:`~orchestration.master.options.RunOptions` and
:class:`~orchestration.master.options.OutputOptions`: each field's ``cli`` metadata gives its
flag (and aliases), help text and argparse details, its default is the field's.

    add_run_arguments(parser, "stop_time", "step")   # these fields' arguments, in this order
    add_run_arguments(parser)                        # every other one the command line offers
    options, output = run_options(args), output_options(args, out_dir)

``--quiet`` (no progress bar, and no metrics or notes printed), ``--out`` (its default is the
command's), ``--wait-for-lock`` and ``--figure-format`` (shared with sweep, figures, reproduce:
``orchestration.cli.options``) are the command's own.
"""

from __future__ import annotations

import dataclasses

from ..master.options import OutputOptions, RunOptions, field_default

#: the options classes whose fields the command line offers, in the order searched
CLASSES = (RunOptions, OutputOptions)


def cli_fields() -> list[dataclasses.Field]:
    """Every field of :data:`CLASSES` that the command line offers (has ``cli`` metadata)."""
    return [f for cls in CLASSES for f in dataclasses.fields(cls) if f.metadata["cli"]]


def _field(name: str) -> dataclasses.Field:
    for f in cli_fields():
        if f.name == name:
            return f
    raise ValueError(f"run option {name!r}: not one the command line offers; those it offers: "
                     f"{', '.join(f.name for f in cli_fields())}")


def dest(f: dataclasses.Field) -> str:
    """The argparse destination of field ``f``: its name, or the flag's for an inverted one
    (``--no-figures``: ``no_figures``)."""
    cli = f.metadata["cli"]
    return cli["flag"].lstrip("-").replace("-", "_") if cli.get("invert") else f.name


def help_text(f: dataclasses.Field) -> str:
    """The help of field ``f``'s argument: its template, ``{default}`` the field's default."""
    text = f.metadata["cli"]["help"]
    text = text() if callable(text) else text
    return text.format(default=field_default(f)) if "{default" in text else text


def argument(f: dataclasses.Field) -> tuple[tuple[str, ...], dict]:
    """(flags, keywords) of ``parser.add_argument`` for field ``f``."""
    cli = f.metadata["cli"]
    flags = (cli["flag"], *cli.get("aliases", ()))
    if cli.get("invert"):
        return flags, {"action": "store_true", "help": help_text(f)}
    keywords = {"dest": f.name, "help": help_text(f),
                "default": cli["given"] if "given" in cli else field_default(f)}
    if isinstance(field_default(f), bool) and "action" not in cli:
        keywords["action"] = "store_true"
    for key in ("type", "action", "metavar"):
        if key in cli:
            keywords[key] = cli[key]
    if "choices" in cli:
        keywords["choices"] = cli["choices"]() if callable(cli["choices"]) else cli["choices"]
    return flags, keywords


def add_run_arguments(parser, *names: str) -> None:
    """The arguments of the fields ``names`` (in that order); no names: every field the
    command line offers that ``parser`` does not have yet."""
    added = parser.__dict__.setdefault("_run_options_added", set())
    chosen = [_field(name) for name in names] if names else \
        [f for f in cli_fields() if f.name not in added]
    for f in chosen:
        flags, keywords = argument(f)
        parser.add_argument(*flags, **keywords)
        added.add(f.name)


def _given(args, cls) -> dict:
    """The fields of ``cls`` that ``args`` has an argument for, as given (a value equal to the
    argument's "not given" default left out: the field's default then)."""
    values = {}
    for f in dataclasses.fields(cls):
        cli = f.metadata["cli"]
        name = dest(f) if cli else f.name
        if not hasattr(args, name):
            continue
        value = getattr(args, name)
        if cli and cli.get("invert"):
            value = not value
        elif cli and "given" in cli and value == cli["given"]:
            continue
        values[f.name] = value
    return values


def run_options(args, **fixed) -> RunOptions:
    """The RunOptions of parsed ``args`` (``--quiet``: no progress bar), ``fixed`` over them."""
    values = _given(args, RunOptions)
    if hasattr(args, "quiet"):
        values["progress"] = not args.quiet
    return RunOptions(**{**values, **fixed})


def output_options(args, out_dir) -> OutputOptions:
    """The OutputOptions of parsed ``args``, writing into ``out_dir``."""
    return OutputOptions(**{**_given(args, OutputOptions), "out_dir": out_dir})


__all__ = ["CLASSES", "add_run_arguments", "argument", "cli_fields", "dest", "help_text",
           "output_options", "run_options"]
