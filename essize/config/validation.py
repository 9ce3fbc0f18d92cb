"""Pydantic's validation errors as essize problems: key path, value, what is expected and
the file line."""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel, ValidationError

from essize.config.reading import NON_FINITE_TEXT, NOT_FINITE
from essize.config.study import Study
from essize.errors import MISSING, Problem


def _annotation_models(annotation: Any) -> list[type[BaseModel]]:
    """The config models inside an annotation (``Run | None`` -> [Run])."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    found: list[type[BaseModel]] = []
    for arg in getattr(annotation, "__args__", ()) or ():
        found += _annotation_models(arg)
    return found


def _list_item(annotation: Any) -> Any:
    """The item annotation of a list annotation (``list[X] | None`` -> X)."""
    if getattr(annotation, "__origin__", None) is list:
        return annotation.__args__[0]
    for arg in getattr(annotation, "__args__", ()) or ():
        if getattr(arg, "__origin__", None) is list:
            return arg.__args__[0]
    return annotation


def _walk_loc(loc: Sequence[str | int], root: type[BaseModel] | None = None
              ) -> tuple[tuple[str, ...], type[BaseModel] | None]:
    """Clean a pydantic error location into the user's key path.

    Walks the location along the models: a part that is not a field of the current model but
    names one member of a union of models (pydantic's union tag) selects that member and is
    dropped; list indices and mapping keys are kept. Returns the path and the model that
    holds its last key (for listing the allowed keys of an unknown key).
    """
    ann: Any = root or Study
    out: list[str] = []
    parent: type[BaseModel] | None = root or Study
    for part in loc:
        key = str(part)
        if isinstance(part, int):            # a list index: go into the list's items
            out.append(key)
            ann = _list_item(ann)
            continue
        models = _annotation_models(ann)
        if len(models) > 1:
            tagged = [m for m in models if key in (m.__name__, _tag_of(m))]
            if tagged and not any(key in m.model_fields for m in models):
                ann = tagged[0]
                continue
        model = models[0] if len(models) == 1 else None
        out.append(key)
        parent = model
        if model is not None:
            field = model.model_fields.get(key)
            ann = field.annotation if field is not None else None
        else:
            args = getattr(ann, "__args__", ()) or ()
            ann = args[-1] if args else None  # list[X] -> X, dict[K, X] -> X
    return tuple(out), parent


def _tag_of(model: type[BaseModel]) -> str | None:
    """The discriminator value of a model in a tagged union (its ``kind`` literal), if any."""
    field = model.model_fields.get("kind")
    args = getattr(field.annotation, "__args__", ()) if field is not None else ()
    return str(args[0]) if len(args) == 1 else None


def problems_from_validation(
    exc: ValidationError,
    lines: dict[tuple[str, ...], int],
    set_paths: set[tuple[str, ...]],
    source: str,
    set_label: str = "--set",
    root: type[BaseModel] | None = None,
) -> list[Problem]:
    """Every validation error as a Problem with its key path (below ``root``, default the
    Study), value, expectation and file line."""
    problems: list[Problem] = []
    seen: set[tuple[str, str]] = set()
    for err in exc.errors(include_url=False):
        loc, parent = _walk_loc(err["loc"], root)
        path = ".".join(loc)
        kind = err["type"]
        value = err.get("input", MISSING)
        if kind == "extra_forbidden":
            allowed = sorted(parent.model_fields) if parent else []
            near = difflib.get_close_matches(loc[-1], allowed, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            expected = f"unknown key{hint}; expected one of: {', '.join(allowed)}"
            if isinstance(value, dict | list):
                value = MISSING  # a whole unknown block is no use in the message
        elif kind == "missing":
            expected = "required key is missing"
            value = MISSING
        elif kind == "value_error":
            expected = str(err["msg"]).removeprefix("Value error, ")
            value = MISSING
        else:
            expected = _expectation(err)
        if (path, expected) in seen:
            continue
        seen.add((path, expected))
        line = next((lines[loc[:i]] for i in range(len(loc), 0, -1) if loc[:i] in lines), None)
        # an override at this key or above it supplied the value; one below it only took part
        from_set = any(loc[: len(p)] == p for p in set_paths)
        below = any(p[: len(loc)] == loc and p != loc for p in set_paths)
        if from_set and kind != "missing":
            problems.append(Problem(path, value, expected, None, set_label))
        elif below:
            problems.append(Problem(path, value, expected, line, f"{source} with {set_label}"))
        else:
            problems.append(Problem(path, value, expected, line, source))
    return problems


def _expectation(err: dict) -> str:
    ctx = err.get("ctx", {}) or {}
    kind = err["type"]
    bounds = {"greater_than": "> {gt}", "greater_than_equal": ">= {ge}",
              "less_than": "< {lt}", "less_than_equal": "<= {le}"}
    if kind in bounds:
        return "expected a number " + bounds[kind].format(**ctx)
    if kind == "finite_number" or (
            kind in {"float_type", "float_parsing", "int_type", "int_parsing"}
            and isinstance(err.get("input"), str)
            and err["input"].strip().lower() in NON_FINITE_TEXT):
        return NOT_FINITE
    if kind in {"float_type", "int_type", "int_from_float", "float_parsing", "int_parsing"}:
        want = "a whole number" if kind.startswith("int") else "a number"
        return f"expected {want}"
    if kind == "literal_error":
        return "expected one of " + str(ctx.get("expected", ""))
    if kind in {"model_type", "dict_type", "model_attributes_type"}:
        return "expected a mapping of keys"
    if kind == "string_type":
        if str(err["loc"][-1]).endswith("_hhmm"):
            return ("expected a clock time in quotes, e.g. '07:30' (YAML reads an unquoted "
                    "7:30 as the number 450)")
        return "expected a text string"
    return str(err["msg"]).lower()
