"""Checks shared by the typed config dataclasses.

Every config calls :func:`check_choices` in ``__post_init__``, so a typo in a ``Literal``
field (``method="maxmargin"``) fails at construction with the allowed values, instead of
quietly selecting another code path.
"""

from __future__ import annotations

import dataclasses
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


def check_choices(config: Any) -> None:
    """Raise a ValueError naming the first ``Literal`` field (or element of a
    ``tuple[Literal, ...]`` field) whose value is not one of the allowed choices."""
    hints = typing.get_type_hints(type(config))
    for field in dataclasses.fields(config):
        annotation = hints[field.name]
        value = getattr(config, field.name)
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
