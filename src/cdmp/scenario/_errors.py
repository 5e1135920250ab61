"""The one-line message of a scenario that the schema refuses: the first of pydantic's errors as
``field message``, the field's path in the file's own terms (``safe_set.avoid[0].radius``, without
pydantic's union tags) and what is wrong with its value, cut short (:func:`_short`).
"""

from __future__ import annotations

import reprlib
import types
import typing
from typing import Annotated, Union

from pydantic import BaseModel, ValidationError

from ..errors import ScenarioError
from ._spec import GOAL_FORMS, SHAPES, ScenarioSpec


def _validate(path, data):
    try:
        return ScenarioSpec.model_validate(data)
    except ValidationError as err:
        # an unknown field first: a misspelt name is what leaves the right one missing
        errors = sorted(err.errors(), key=lambda e: e["type"] != "extra_forbidden")
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise ScenarioError(path, _describe(errors[0]) + more) from None


def _options(annotation):
    """The alternatives of an annotation: ``Annotated``/``Optional``/unions unwrapped."""
    if typing.get_origin(annotation) is Annotated:
        return _options(typing.get_args(annotation)[0])
    if typing.get_origin(annotation) in (Union, types.UnionType):
        return [o for a in typing.get_args(annotation) for o in _options(a)]
    return [annotation]


def _walk(loc):
    """Follow a pydantic error location through the schema.

    Returns
    -------
    path : str
        Dotted field path with ``[i]`` indices and without union tags (``safe_set.avoid[0].radius``).
    model : type or None
        The schema model at the end of ``loc``, if it is one.
    """
    node, path = ScenarioSpec, ""
    for key in loc:
        nxt = None
        for option in _options(node):
            if (key == "list" and typing.get_origin(option) is list) or (
                key == "mapping" and isinstance(option, type) and issubclass(option, BaseModel)
            ):
                nxt = option  # a list-or-mapping field's tag (:func:`_kind`): not part of the path
            elif isinstance(key, int) and typing.get_origin(option) is list:
                nxt, path = typing.get_args(option)[0], f"{path}[{key}]"
            elif isinstance(option, type) and issubclass(option, BaseModel):
                if key in option.model_fields:
                    nxt, path = option.model_fields[key].annotation, f"{path}.{key}" if path else key
                elif option.model_fields.get("type") and key in typing.get_args(
                    option.model_fields["type"].annotation
                ):
                    nxt = option  # a discriminated union's tag: not part of the path
            if nxt is not None:
                break
        if nxt is None:
            return ".".join([path] + [str(k) for k in loc[loc.index(key) :]]).strip("."), None
        node = nxt
    models = [o for o in _options(node) if isinstance(o, type) and issubclass(o, BaseModel)]
    return path, models[0] if len(models) == 1 else None


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 2, 4, 3, 30, 30


def _short(value):
    """A repr of at most 40 characters, built from the value's first few items only: a huge (or
    alias-shared) value must not be written out in full to be cut."""
    text = _REPR.repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _describe(e):
    """One pydantic error as ``field message``."""
    kind, ctx, value = e["type"], e.get("ctx", {}), e.get("input")
    if kind == "extra_forbidden":
        path, _ = _walk(e["loc"])
        _, parent = _walk(e["loc"][:-1])
        known = ", ".join(f for f in parent.model_fields if f != "type") if parent else ""
        return f"{path} is not a known field" + (f" (known: {known})" if known else "")
    path, _ = _walk(e["loc"])
    if kind == "union_tag_invalid":
        return f"{path}.type {ctx['tag']!r} is not a shape type; use one of {', '.join(SHAPES)}"
    if kind == "union_tag_not_found":
        return f"{path} needs a 'type', one of {', '.join(SHAPES)}"
    rules = {
        "missing": "is required",
        "finite_number": f"must be a finite number, got {_short(value)}",
        "float_type": f"must be a number, got {_short(value)}",
        "int_type": f"must be an integer, got {_short(value)}",
        "string_type": f"must be a string, got {_short(value)}",
        "list_type": f"must be a list, got {_short(value)}",
        "model_type": f"must be a mapping of fields, got {_short(value)}",
        "goal_form": f"must be {GOAL_FORMS}, got {_short(value)}",
        "literal_error": f"must be one of {ctx.get('expected')}, got {_short(value)}",
        "greater_than": f"must be > {ctx.get('gt', 0):g}, got {_short(value)}",
        "greater_than_equal": f"must be >= {ctx.get('ge', 0):g}, got {_short(value)}",
        "less_than_equal": f"must be <= {ctx.get('le', 0):g}, got {_short(value)}",
        "too_long": f"has more than {ctx.get('max_length')} items",
        "value_error": e["msg"].removeprefix("Value error, "),
    }
    message = rules.get(kind) or f"{e['msg'][:1].lower()}{e['msg'][1:]}, got {_short(value)}"
    return f"{path} {message}" if path else message
