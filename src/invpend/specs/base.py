"""What every spec shares: a frozen, strict pydantic model, typed numbers, and
pydantic's errors turned into the project's one-line messages.

A spec validates a TOML table once.  Its field defaults are the defaults (typed
nowhere else); its field descriptions and bounds are the JSON Schema editors
read and the README's reference is generated from.  A validation error becomes
one :class:`ScenarioError` line naming the key in the file's own words
(``controller.q_diag``, ``disturbance[0].width``) and the allowed range.
"""

from __future__ import annotations

import re
import types
import typing
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError
from pydantic_core import PydanticCustomError

from ..errors import InputFileError

#: bounds that keep a run finite: times [s] and forces [N]
MAX_TIME, MAX_FORCE = 1e6, 1e6

#: a finite number (TOML integer or float; not a boolean, not a string)
Num = Annotated[float, Strict()]
Int = Annotated[int, Strict()]
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict()]
Vec2 = Annotated[tuple[Num, ...], Field(min_length=2, max_length=2)]
Vec4 = Annotated[tuple[Num, ...], Field(min_length=4, max_length=4)]

#: in a custom error, replaced by where it happened ("controller", "disturbance[1]")
HERE = "<here>"


class ScenarioError(InputFileError):
    """A scenario or sweep file is malformed or has an invalid value."""


class Spec(BaseModel):
    """Base of every spec: unknown keys are errors, values are immutable, numbers finite."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def fail(text: str) -> PydanticCustomError:
    """An error raised inside a validator; ``HERE`` in ``text`` becomes its location.

    Parameters
    ----------
    text : str
        The one-line message, with :data:`HERE` where the key's path goes.

    Returns
    -------
    pydantic_core.PydanticCustomError
        To be raised; :func:`message` turns it into the line.
    """
    return PydanticCustomError("invpend", "{text}", {"text": text})


def check_tagged_keys(data: Any, tag: str, default: str | None, keys: dict[str, set[str]], noun: str) -> Any:
    """Before a tagged union (controller types, observer types): fill the default tag,
    and say whether a key is unknown to every variant or only to this one.

    Parameters
    ----------
    data : object
        The raw table (anything else is passed on for pydantic to reject).
    tag : str
        The tag key (``"type"``, ``"kind"``).
    default : str or None
        The tag value of a table without one (``"lqr"`` for a controller), or None.
    keys : dict of str to set of str
        Each variant's keys by tag value (:func:`variant_keys`).
    noun : str
        What the table is, for the message (``"controller"``).

    Returns
    -------
    object
        ``data``, with the default tag filled in.
    """
    if not isinstance(data, dict):
        return data
    if default is not None and tag not in data:
        data = {tag: default, **data}
    kind = data.get(tag)
    if not isinstance(kind, str) or kind not in keys:
        return data  # the union reports a missing or unknown tag
    known = set().union(*keys.values()) | {tag}
    unknown = sorted(set(data) - known)
    if unknown:
        raise fail(f"unknown key '{HERE}.{unknown[0]}'; allowed in {HERE}: {', '.join(sorted(known))}")
    wrong = sorted(set(data) - keys[kind] - {tag})
    if wrong:
        own = ", ".join(sorted(keys[kind])) or "none"
        raise fail(f"key '{HERE}.{wrong[0]}' does not apply to {noun} {tag} {kind!r} (its keys: {own})")
    return data


def variant_keys(*members: type[Spec], tag: str) -> dict[str, set[str]]:
    """Each variant's keys by its tag value.

    Parameters
    ----------
    *members : type
        The specs of a tagged union.
    tag : str
        The tag key.

    Returns
    -------
    dict of str to set of str
        Tag value to the variant's other keys.
    """
    return {_tag_values(m, tag)[0]: set(m.model_fields) - {tag} for m in members}


# ---- pydantic errors -> one line ---------------------------------------------


def _unwrap(tp) -> list:
    """The candidate types behind an annotation (Annotated, Optional, unions)."""
    origin = typing.get_origin(tp)
    if origin is Annotated:
        return _unwrap(typing.get_args(tp)[0])
    if origin in (typing.Union, types.UnionType):
        return [t for a in typing.get_args(tp) for t in _unwrap(a) if t is not type(None)]
    return [tp]


def _tag_values(model, tag: str) -> tuple:
    field = model.model_fields.get(tag)
    if field is None or typing.get_origin(field.annotation) is not typing.Literal:
        return ()
    return typing.get_args(field.annotation)


def _walk(root: type[BaseModel], loc: tuple) -> tuple[str, type | None, Any]:
    """The file's name for ``loc`` (union tags dropped), the model holding its last key, and that key's field."""
    path, current, parent, field = "", [root], None, None
    for part in loc:
        models = [c for c in current if isinstance(c, type) and issubclass(c, BaseModel)]
        if isinstance(part, int):
            nxt = []
            for c in current:
                if typing.get_origin(c) in (list, tuple):
                    nxt += [t for a in typing.get_args(c) if a is not Ellipsis for t in _unwrap(a)]
            path += f"[{part}]"
            current = nxt
            continue
        tagged = [m for m in models if any(part in _tag_values(m, t) for t in ("type", "kind"))]
        if len(models) > 1 and tagged:  # the union's tag: not a key of the file
            current = tagged
            continue
        owner = next((m for m in models if part in m.model_fields), models[0] if models else None)
        parent = owner
        field = owner.model_fields.get(part) if owner is not None else None
        path = f"{path}.{part}" if path else str(part)
        current = _unwrap(field.annotation) if field is not None else []
    return path, parent, field


def _choices(expected: str) -> str:
    return ", ".join(re.findall(r"'([^']*)'", expected)) or expected


def _got(v) -> str:
    return f"{v:g}" if isinstance(v, float) else repr(v)


def message(error: dict, root: type[BaseModel], top: str) -> str:
    """One pydantic error as one line in the file's words.

    Parameters
    ----------
    error : dict
        One entry of ``ValidationError.errors()``.
    root : type
        The spec model validated.
    top : str
        The file's name for its top level (``"scenario"``).

    Returns
    -------
    str
        The message, naming the key as written in the file and what is allowed.
    """
    loc = tuple(error["loc"])
    if loc and loc[-1] == "[key]":  # a table with fixed key names (robustness.spread)
        path, _, _ = _walk(root, loc[:-2])
        return f"unknown key '{path}.{loc[-2]}'"
    path, parent, field = _walk(root, loc)
    kind, ctx, value = error["type"], error.get("ctx") or {}, error.get("input")
    if kind == "invpend":
        return ctx["text"].replace(HERE, path or top)
    if kind == "extra_forbidden":
        allowed = ", ".join(sorted(parent.model_fields)) if parent is not None else ""
        parent_path = path.rsplit(".", 1)[0] if "." in path else top
        return f"unknown key {path!r}; allowed in {parent_path}: {allowed}"
    if kind == "missing":
        hint = f" ({field.description})" if field is not None and field.description else ""
        return f"missing key {path!r}{hint}"
    if kind == "union_tag_invalid":
        tag = ctx["discriminator"].strip("'")
        return f"{path}.{tag} must be one of {_choices(ctx['expected_tags'])}, got {ctx['tag']!r}"
    if kind == "union_tag_not_found":
        tag = ctx["discriminator"].strip("'")
        members = _unwrap(field.annotation) if field is not None else []
        if members and typing.get_origin(members[0]) in (list, tuple):
            members = [t for a in typing.get_args(members[0]) if a is not Ellipsis for t in _unwrap(a)]
        tags = [v for m in members if isinstance(m, type) for v in _tag_values(m, tag)]
        return f"missing key '{path}.{tag}'" + (f" ({', '.join(tags)})" if tags else "")
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values()))
        return f"{path} must be {op} {bound:g}, got {_got(value)}"
    if kind in ("float_type", "float_parsing", "finite_number"):
        return f"{path} must be a finite number, got {_got(value)}"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"{path} must be an integer, got {_got(value)}"
    if kind in ("bool_type", "bool_parsing"):
        return f"{path} must be true or false, got {_got(value)}"
    if kind == "string_type":
        return f"{path} must be a string, got {_got(value)}"
    if kind == "literal_error":
        return f"{path} must be one of {_choices(ctx['expected'])}, got {_got(value)}"
    if kind in ("too_short", "too_long"):
        n = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        return f"{path} must have {n} entries, got {ctx.get('actual_length')}"
    if kind in ("list_type", "tuple_type"):
        return f"{path} must be a list, got {_got(value)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"{path or top} must be a table"
    return f"{path or top}: {error['msg']}"


def _rank(error: dict) -> int:
    # what a reader fixes first: a key that does not exist, then a key that is missing
    return {"extra_forbidden": 0, "invpend": 1, "missing": 2}.get(error["type"], 3)


def validate(model: type[Spec], data: Any, *, top: str, error: type[ScenarioError] = ScenarioError):
    """``model`` from ``data``, or ``error`` with the first problem in one line.

    Parameters
    ----------
    model : type
        The spec model.
    data : object
        The parsed file (a table).
    top : str
        The file's name for its top level.
    error : type
        The :class:`ScenarioError` subclass to raise.

    Returns
    -------
    Spec
        The validated spec.
    """
    if not isinstance(data, dict):
        raise error(f"{top} must be a table")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = min(exc.errors(include_url=False), key=_rank)
        raise error(message(first, model, top)) from None


def schema_of(model: type[Spec], title: str) -> dict:
    """The JSON Schema (draft 2020-12) of a spec file.

    pydantic writes a tagged union as ``oneOf``; a controller table without
    ``type`` is an LQR (and can match several variants), so the schema says ``anyOf``.

    Parameters
    ----------
    model : type
        The spec model.
    title : str
        The schema's title.

    Returns
    -------
    dict
        The schema, strict-JSON ready.
    """
    schema = model.model_json_schema()

    def relax(node):
        if isinstance(node, dict):
            if "oneOf" in node and "discriminator" in node:
                node["anyOf"] = node.pop("oneOf")
                node.pop("discriminator")
            for v in node.values():
                relax(v)
        elif isinstance(node, list):
            for v in node:
                relax(v)

    relax(schema)
    schema.pop("title", None)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, **schema}
