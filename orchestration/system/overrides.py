"""The parsing of a run's overrides: ``--set`` (:func:`parse_value`, :func:`split_assignments`),
``--replace`` (:func:`parse_replacements`) and ``--map`` (:func:`parse_map`), and ``compare``'s
sided entries of the last two (:func:`split_sides`).

Each takes the command line's texts (``COMPONENT.PARAMETER=VALUE``, ...) or the Python API's
dicts and gives plain dicts; a malformed entry is a ValueError naming the option, the entry and
the form expected. Only text is parsed here: whether the names exist is checked against the
system and its FMUs (``checks``, ``replacement``). This module imports nothing of the project,
so the API, the run label, the container and the sweep all parse alike.
"""

from __future__ import annotations


def parse_value(literal: str):
    """A --set value: true/false, an integer, a real, a list of them in brackets ("[1, 2.5]",
    an FMI 3.0 array's values, row-major), else the string itself."""
    text = literal.strip()
    if len(text) >= 2 and text[0] == "[" and text[-1] == "]":
        inner = text[1:-1].strip()
        return [parse_value(item) for item in inner.split(",")] if inner else []
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return text


def split_assignments(assignments: dict | list | None) -> dict[str, dict]:
    """{"comp.param": value} or ["comp.param=value", ...] -> {comp: {param: value}}."""
    result: dict[str, dict] = {}
    if assignments is None:
        return result
    if isinstance(assignments, dict):
        items = list(assignments.items())
    else:
        items = []
        for text in assignments:
            if "=" not in text:
                raise ValueError(f"--set {text!r}: expected COMPONENT.PARAMETER=VALUE")
            key, value = text.split("=", 1)
            items.append((key, parse_value(value)))
    for key, value in items:
        if "." not in key:
            raise ValueError(f"--set {key!r}: expected COMPONENT.PARAMETER (e.g. plant.EI)")
        component, parameter = key.split(".", 1)
        result.setdefault(component, {})[parameter] = value
    return result


def parse_replacements(replace: dict | list | None) -> dict[str, str]:
    """{"actuator": "path/Other.fmu"} or ["actuator=path/Other.fmu"] -> {component: path}."""
    if not replace:
        return {}
    if isinstance(replace, dict):
        return {str(name): str(path) for name, path in replace.items()}
    result = {}
    for text in replace:
        name, separator, path = str(text).partition("=")
        if not (separator and name and path):
            raise ValueError(f"--replace {text!r}: expected COMPONENT=PATH.fmu "
                             "(e.g. actuator=build/fmus/FaultyActuatorC.fmu)")
        result[name] = path
    return result


def split_sides(entries: list | None, sides, option: str) -> dict[str, list[str]]:
    """``[SIDE:]ENTRY`` entries of ``option`` (``compare``'s ``--replace`` and ``--map``) as
    {side: [ENTRY, ...]} for every side of ``sides``: an entry without a side is every side's,
    as a common ``--set`` is. ValueError for a side that is not one of ``sides``. The entries
    themselves are parsed as ``run`` parses them (:func:`parse_replacements`, :func:`parse_map`)."""
    result = {side: [] for side in sides}
    form, example = _SIDED_FORMS[option]
    for text in entries or []:
        text = str(text)
        key = text.partition("=")[0]
        side, colon, rest = text.partition(":") if ":" in key else ("", "", text)
        if colon and side not in result:
            raise ValueError(f"{option} {text!r}: no side {side!r}; expected [SIDE:]{form} "
                             f"with SIDE one of {', '.join(result)} (none: every side)")
        if not rest.partition("=")[0] or not rest.partition("=")[2]:
            raise ValueError(f"{option} {text!r}: expected [SIDE:]{form} (e.g. {example})")
        for name in [side] if colon else result:
            result[name].append(rest)
    return result


#: option -> (the form of its sided entries, an example) for split_sides's messages
_SIDED_FORMS = {"--replace": ("COMPONENT=PATH.fmu", "baseline:controller=MyLaw.fmu"),
                "--map": ("COMPONENT.NAME=VARIABLE", "baseline:controller.theta=y_meas")}


def parse_map(entries: dict | list | None) -> dict[str, dict[str, str]]:
    """{"controller.theta": "y_meas"} or ["controller.theta=y_meas"] -> {component: {system
    name: replacement's name}}."""
    if not entries:
        return {}
    if isinstance(entries, dict):
        items = [(str(key), str(value)) for key, value in entries.items()]
    else:
        items = []
        for text in entries:
            key, separator, value = str(text).partition("=")
            items.append((key, value) if separator else (key, ""))
    result: dict[str, dict[str, str]] = {}
    for key, value in items:
        component, dot, name = key.partition(".")
        if not (component and dot and name and value):
            raise ValueError(f"--map {key}={value}: expected COMPONENT.NAME=VARIABLE (the "
                             "system's connector or parameter NAME of COMPONENT is the "
                             "replacement's VARIABLE, e.g. controller.theta=y_meas)")
        result.setdefault(component, {})[name] = value
    return result
