"""Checks shared by the typed config dataclasses.

Every config calls :func:`check_choices` in ``__post_init__``, so a typo in a ``Literal``
field (``method="maxmargin"``) fails at construction with the allowed values, instead of
quietly selecting another code path, and a float field holding nan fails there too: nan
compares False with everything, so it slips through a range check written as
``if x <= 0: raise`` (only ``if not x > 0`` catches it).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any, Literal, get_args, get_origin


def _allowed(annotation: Any) -> tuple[Any, ...] | None:
    """The values a ``Literal[...]`` (possibly ``Literal | None``) annotation allows."""
    origin = get_origin(annotation)
    if origin is Literal:
        return get_args(annotation)
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        values: list[Any] = []
        for member in get_args(annotation):
            if member is type(None):
                values.append(None)
                continue
            allowed = _allowed(member)
            if allowed is None:
                return None
            values.extend(allowed)
        return tuple(values)
    return None


def holds_nan(value: Any) -> bool:
    """Whether ``value`` is a float nan or a (nested) tuple with one among its entries."""
    if isinstance(value, tuple):
        return any(holds_nan(item) for item in value)
    return isinstance(value, float) and math.isnan(value)


def nan_fields(config: Any) -> list[str]:
    """Dotted names of the fields of a (nested) config instance that hold nan."""
    def value(name: str) -> Any:
        found = config
        for part in name.split("."):
            found = getattr(found, part)
        return found

    return [name for name in leaf_fields(config) if holds_nan(value(name))]


def check_choices(config: Any) -> None:
    """Raise a ValueError naming the first ``Literal`` field (or element of a
    ``tuple[Literal, ...]`` field) whose value is not one of the allowed choices, or the
    first field (or entry of a tuple field) that is a float nan."""
    hints = typing.get_type_hints(type(config))
    for field in dataclasses.fields(config):
        annotation = hints[field.name]
        value = getattr(config, field.name)
        if holds_nan(value):
            raise ValueError(f"{field.name}: expected a number, got {value!r}")
        if get_origin(annotation) is tuple:
            element = get_args(annotation)[0]
            allowed = _allowed(element)
            if allowed is not None:
                for item in value:
                    if item not in allowed:
                        raise ValueError(f"{field.name}: expected each entry in "
                                         f"{list(allowed)}, got {item!r}")
            continue
        allowed = _allowed(annotation)
        if allowed is not None and value not in allowed:
            raise ValueError(f"{field.name}: expected one of {list(allowed)}, got {value!r}")


def check_ranges(config: Any, *, counts: tuple[str, ...] = (), non_negative: tuple[str, ...] = (),
                 positive: tuple[str, ...] = (), fractions: tuple[str, ...] = ()) -> None:
    """Raise a ValueError naming the first field out of its range: ``counts`` are integers
    (or tuples of them) >= 1, ``non_negative`` numbers >= 0, ``positive`` finite numbers > 0,
    ``fractions`` numbers (or tuples of them) in [0, 1]; None passes (an unset option)."""
    rules = [(counts, lambda v: v >= 1, ">= 1"), (non_negative, lambda v: v >= 0, ">= 0"),
             (positive, lambda v: 0 < v < float("inf"), "a finite value > 0"),
             (fractions, lambda v: 0 <= v <= 1, "a value in [0, 1]")]
    for names, valid, wanted in rules:
        for name in names:
            value = getattr(config, name)
            items = value if isinstance(value, tuple) else () if value is None else (value,)
            each = "each entry " if isinstance(value, tuple) else ""
            for item in items:
                if not valid(item):
                    raise ValueError(f"{name}: expected {each}{wanted}, got {value!r}")


def from_dict(cls: type[Any], data: Any) -> Any:
    """Rebuild a (nested) config dataclass from its JSON form, guided by the type hints:
    nested dataclasses are rebuilt, JSON lists become tuples where a field is a tuple.
    Unknown keys raise a ValueError naming them; missing keys take the field's default."""
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"cls: expected a dataclass type, got {cls!r}")
    if not isinstance(data, dict):
        raise ValueError(f"{cls.__name__}: expected a JSON object, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown field(s) {unknown}; expected some of "
                         f"{sorted(names)}")
    return cls(**{name: value_from_json(hints[name], value) for name, value in data.items()})


def value_from_json(annotation: Any, value: Any) -> Any:
    """``value`` (JSON) as the type ``annotation`` asks: nested dataclasses rebuilt, lists
    as tuples where the type is a tuple (nested lists of lists as tuples of tuples)."""
    origin = get_origin(annotation)
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        return from_dict(annotation, value)
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        if value is None:
            return None
        members = [m for m in get_args(annotation) if m is not type(None)]
        return value_from_json(members[0], value) if len(members) == 1 else value
    if origin is tuple and isinstance(value, list):
        args = get_args(annotation)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(value_from_json(args[0], v) for v in value)
        return tuple(value_from_json(a, v) for a, v in zip(args, value, strict=True))
    return value


def leaf_fields(config: Any, prefix: str = "") -> list[str]:
    """Dotted names of every non-dataclass field of a (nested) config instance."""
    names = []
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            names += leaf_fields(value, f"{prefix}{field.name}.")
        else:
            names.append(prefix + field.name)
    return names


def cli_flags(cls: type[Any]) -> dict[str, str]:
    """The command-line flag tyro gives each leaf field of a (nested) config dataclass, by
    dotted field name: ``learner.trainer.optim.learning_rate`` ->
    ``--learner.trainer.optim.learning-rate``. A field annotated
    ``tyro.conf.OmitArgPrefixes`` drops the prefixes of everything under it (``world.size``
    -> ``--size``); ``tyro.conf.Suppress`` fields have no flag and are left out. A ``bool``
    field's flag is its ``--name`` form (tyro adds ``--no-name``)."""
    import tyro

    flags: dict[str, str] = {}

    def walk(kind: type[Any], dotted: str, shown: str | None) -> None:
        """``shown``: the flag prefix of ``kind``'s fields, None once prefixes are omitted."""
        hints = typing.get_type_hints(kind, include_extras=True)
        for field in dataclasses.fields(kind):
            if not field.init:
                continue
            annotation = hints[field.name]
            markers: tuple[Any, ...] = ()
            while get_origin(annotation) is typing.Annotated:
                annotation, *extra = get_args(annotation)
                markers += tuple(extra)
            if tyro.conf.Suppress in markers:
                continue
            name = field.name.replace("_", "-")
            if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
                inner = None if shown is None or tyro.conf.OmitArgPrefixes in markers \
                    else f"{shown}{name}."
                walk(annotation, f"{dotted}{field.name}.", inner)
            else:
                flags[dotted + field.name] = f"--{shown or ''}{name}"

    walk(cls, "", "")
    return flags
