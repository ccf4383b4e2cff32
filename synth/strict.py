"""Turn pydantic validation errors into one message with file, line and column."""
from __future__ import annotations

import difflib
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError

from .errors import InputError
from .yamlio import key_position, position_of

__all__ = ["StrictModel", "validate_document"]


class StrictModel(BaseModel):
    """Base of every file schema: unknown keys are errors, values are not coerced from strings."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _fields_at(model: type[BaseModel], loc: tuple) -> list[str]:
    """Field names valid at the mapping that holds ``loc[-1]`` (best effort)."""
    cls: Any = model
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        fields = getattr(cls, "model_fields", None)
        if not fields or part not in fields:
            return []
        ann = fields[part].annotation
        cls = _model_in(ann)
        if cls is None:
            return []
    fields = getattr(cls, "model_fields", None) or {}
    names = []
    for name, f in fields.items():
        names.append(f.alias or name)
    return names


def _model_in(ann) -> type[BaseModel] | None:
    import typing
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in typing.get_args(ann):
        m = _model_in(a)
        if m is not None:
            return m
    return None


def validate_document(model: type[BaseModel], data: Any, path: str, error_cls: type[InputError],
                      what: str = "file"):
    """Validate a YAML document against a schema.

    Parameters
    ----------
    model : type of StrictModel
        The schema.
    data : Any
        Document from :func:`read_yaml` (keeps positions).
    path : str
        File name for messages.
    error_cls : type
        Error class to raise.
    what : str
        What the document is ("spec", "plant file"), for messages.

    Returns
    -------
    model instance

    Raises
    ------
    error_cls
        Located at the first offending key or value; its message lists every other error of the
        document, each with its own location.
    """
    if not isinstance(data, dict):
        raise error_cls(f"a {what} must be a YAML mapping of keys to values, found "
                        f"{'an empty document' if data is None else type(data).__name__}",
                        position_of(data, (), path))
    try:
        return model.model_validate(data, context={"path": path, "root": data})
    except ValidationError as exc:
        # every error of the file, each located, the first as the error's own location
        found = []
        for e in exc.errors(include_url=False):
            d = _describe(model, data, path, e)
            if d not in found:
                found.append(d)
        (msg, where), rest = found[0], found[1:]
        if rest:
            msg += f" ({len(rest)} more error{'s' if len(rest) > 1 else ''}, below)" + "".join(
                f"\n  {w}: {m}" for m, w in rest)
        raise error_cls(msg, where) from None


def _describe(model, data: Any, path: str, e: dict) -> tuple:
    """One pydantic error as (message, location) in the user's words."""
    loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
    # pydantic adds union-member tags to loc; keep only keys that exist in the document
    loc = _real_loc(data, loc)
    dotted = ".".join(str(p) for p in loc) or "(top level)"
    if e["type"] == "extra_forbidden":
        key = loc[-1]
        valid = _fields_at(model, loc)
        close = difflib.get_close_matches(str(key), valid, n=1, cutoff=0.5)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        exp = f" Valid keys here: {', '.join(valid)}." if valid else ""
        return f"unknown key {key!r}{hint}{exp}", key_position(data, loc, path)
    if e["type"] == "missing":
        return f"missing required key {dotted!r}", position_of(data, loc[:-1], path)
    msg = e["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    found = e.get("input")
    found_s = "" if isinstance(found, (dict, list)) or found is None else f" (found {found!r})"
    return f"{dotted}: {msg}{found_s}", position_of(data, loc, path)


def _real_loc(data: Any, loc: tuple) -> tuple:
    out = []
    node = data
    for part in loc:
        if isinstance(node, dict) and part in node:
            out.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            out.append(part)
            node = node[part]
        elif isinstance(node, dict) and isinstance(part, str) and part in [v for v in node.values()
                                                                          if isinstance(v, str)]:
            continue  # a discriminated union's tag (``controller.pid``): the value of ``family``, not a key
        elif isinstance(node, dict) and part in ("bool", "int", "float", "str") and part not in node:
            continue  # a union member's type tag (``measurement_filter.bool``), not a key of the document
        elif isinstance(node, (dict, list)):
            # a key that is absent (missing / extra on a sub-model): keep it as the last element
            if isinstance(node, dict) and isinstance(part, str) and not part[:1].isupper() and "[" not in part:
                out.append(part)
                break
            continue
        else:
            break
    return tuple(out)
