"""Pydantic models of :class:`~bt_assembly.config.Param` tables, and their errors as one line.

A :class:`~bt_assembly.config.Param` is this project's declaration syntax; validation is
pydantic v2's. :func:`annotation` gives one parameter's type (strict numbers, finite, with
``ge``/``le`` bounds; ``Literal`` choices; a fixed-length tuple for ``vec`` and ``range``, where
one number stands for all elements), :func:`model_of` a table's model (``extra="forbid"``,
one field per parameter with its default and description; cached per table), with the table's
:class:`~bt_assembly.config.Rule` list as one ``model_validator(mode="after")`` that applies
them in order once every field is valid. The same model gives the table's JSON Schema
(:func:`json_schema`), with what JSON Schema can say of the rules.

A :class:`pydantic.ValidationError` is translated back into the
``<file>:<line>: <path>: <reason>`` of :class:`~bt_assembly.errors.ConfigError`: pydantic's
error location names the key (and the element), the YAML loader's
:class:`~bt_assembly.yaml_reader.LineDict` the line. Only the first problem is reported:
unknown keys in file order first, then the parameters in declared order.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Literal

import annotated_types as at
from pydantic import (
    AfterValidator,
    AllowInfNan,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    TypeAdapter,
    ValidationError,
    WithJsonSchema,
    create_model,
    model_validator,
)
from pydantic_core import ErrorDetails, PydanticCustomError

from bt_assembly.config import Param, Rule, RuleBroken, did_you_mean, line_of
from bt_assembly.errors import ConfigError

_NUMBER_ERRORS = ("float_type", "int_type", "int_from_float", "float_parsing", "int_parsing")
_BOUND_ERRORS = ("greater_than_equal", "less_than_equal", "greater_than", "less_than")
_SHAPE_ERRORS = ("shape",)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _limits(p: Param, integer: bool = False) -> tuple[Any, Any]:
    """``p.lo`` and ``p.hi`` as floats (as ints for an integer parameter), so that equal
    bounds are also of one type: ``typing`` caches ``Annotated[...]`` by equality, and a
    ``Ge(0)`` would otherwise stand for a ``Ge(0.0)`` in a later table's JSON Schema."""
    cast = int if integer else float
    return (None if p.lo is None else cast(p.lo)), (None if p.hi is None else cast(p.hi))


def _bounds(p: Param, integer: bool = False) -> list[Any]:
    lo, hi = _limits(p, integer)
    out: list[Any] = []
    if lo is not None:
        out.append(at.Ge(lo))
    if hi is not None:
        out.append(at.Le(hi))
    return out


def _number_schema(p: Param) -> dict[str, Any]:
    lo, hi = _limits(p)
    out: dict[str, Any] = {"type": "number"}
    if lo is not None:
        out["minimum"] = lo
    if hi is not None:
        out["maximum"] = hi
    return out


def _float(p: Param) -> Any:
    return Annotated[(float, Strict(), AllowInfNan(False), *_bounds(p), AfterValidator(float))]


def _elements(n: int) -> Any:
    """A before-validator: one number stands for ``n`` of it; a sequence of ``n`` (not a
    string) passes as a list; anything else is a ``shape`` error."""
    def shape(value: Any) -> Any:
        if _is_number(value):
            return [value] * n
        if isinstance(value, Sequence) and not isinstance(value, str) and len(value) == n:
            return list(value)
        raise PydanticCustomError("shape", "not a sequence of {n}", {"n": n})
    return BeforeValidator(shape)


def _ordered(pair: tuple[float, float]) -> tuple[float, float]:
    if pair[0] > pair[1]:
        raise PydanticCustomError("range_order", "lo > hi", {"lo": pair[0], "hi": pair[1]})
    return pair


def annotation(p: Param) -> Any:
    """The pydantic type of one value of ``p`` (its JSON Schema included)."""
    k = p.kind
    if k == "any":
        return Annotated[Any, WithJsonSchema(dict(p.schema))] if p.schema else Any
    if k == "float":
        return _float(p)
    if k == "int":
        return Annotated[(int, Strict(), *_bounds(p, integer=True), AfterValidator(int))]
    if k == "bool":
        return Annotated[bool, Strict()]
    if k == "str":
        if p.choices:
            return Literal[p.choices]  # type: ignore[valid-type]
        return Annotated[str, Strict()]
    if k in ("vec", "range"):
        n = 2 if k == "range" else (p.size or 1)
        item = _float(p)
        title = "[lo, hi]" if k == "range" else f"list of {n} numbers"
        array = {"type": "array", "title": title, "items": _number_schema(p), "minItems": n,
                 "maxItems": n}
        schema = {"anyOf": [_number_schema(p), array]}
        tup: Any = tuple[(item,) * n]  # type: ignore[misc,valid-type]  # n elements of item
        checks: list[Any] = [_elements(n), WithJsonSchema(schema)]
        if k == "range":
            checks.append(AfterValidator(_ordered))
        return Annotated[(tup, *checks)]
    raise ValueError(f"internal: unknown parameter kind {k!r} of {p.name!r}")


def _field(p: Param) -> Any:
    default: Any = ... if p.required else p.default
    return (annotation(p), Field(default, alias=p.name, description=p.doc or None))


def _key(params: Sequence[Param]) -> tuple[Any, ...]:
    return tuple((p.name, p.kind, repr(p.default), p.doc, p.lo, p.hi, p.choices, p.size,
                  p.required, repr(p.schema)) for p in params)


_MODELS: dict[tuple[Any, ...], type[BaseModel]] = {}
_ADAPTERS: dict[tuple[Any, ...], TypeAdapter[Any]] = {}


def _rule_validator(params: Sequence[Param], rules: Sequence[Rule]) -> Any:
    """The model validator (mode ``after``: it runs once every field is valid) that applies
    ``rules`` in order: each rule's normalised value replaces its key's, and a
    :class:`~bt_assembly.config.RuleBroken` becomes a ``rule`` error naming the key."""
    attrs = {p.name: f"p{i}" for i, p in enumerate(params)}

    def apply(model: BaseModel) -> BaseModel:
        values = {name: getattr(model, attr) for name, attr in attrs.items()}
        for rule in rules:
            try:
                values[rule.key] = rule.check(values[rule.key], values)
            except RuleBroken as exc:
                raise PydanticCustomError("rule", "{reason}", {"key": rule.key,
                                                               "reason": str(exc)}) from None
            setattr(model, attrs[rule.key], values[rule.key])
        return model
    return model_validator(mode="after")(apply)  # type: ignore[arg-type]


def model_of(params: Sequence[Param], title: str = "Params",
             rules: Sequence[Rule] = ()) -> type[BaseModel]:
    """The pydantic model of a parameter table (cached per table, title and rules):
    ``extra="forbid"``; each parameter a field aliased to its name (so no name can clash with
    the model's own attributes), with its default and its description; the ``rules`` applied
    after the fields (:func:`_rule_validator`)."""
    key = (title, *_key(params),
           *((r.key, r.check, repr(r.schema), repr(r.across)) for r in rules))
    model = _MODELS.get(key)
    if model is None:
        fields = {f"p{i}": _field(p) for i, p in enumerate(params)}
        validators = {"rules": _rule_validator(params, rules)} if rules else {}
        model = create_model(title, __config__=ConfigDict(extra="forbid"),  # type: ignore[call-overload]
                             __validators__=validators, **fields)
        _MODELS[key] = model
    return model


def _adapter(p: Param) -> TypeAdapter[Any]:
    key = _key((p,))
    adapter = _ADAPTERS.get(key)
    if adapter is None:
        adapter = _ADAPTERS[key] = TypeAdapter(annotation(p))
    return adapter


def def_ref(name: str) -> dict[str, Any]:
    """A reference to the definition ``name`` of the JSON Schema document a table is put in,
    for a :attr:`~bt_assembly.config.Param.schema` (pydantic would resolve a ``$ref`` itself;
    :func:`json_schema` writes this one as ``$ref``)."""
    return {_REF: f"#/$defs/{name}"}


_REF = "x-bt-ref"


def _refs(value: Any) -> Any:
    if isinstance(value, dict):
        return {("$ref" if k == _REF else k): _refs(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_refs(v) for v in value]
    return value


def json_schema(params: Sequence[Param], title: str = "Params",
                rules: Sequence[Rule] = ()) -> dict[str, Any]:
    """The JSON Schema of a table's model (the YAML keys, their types, bounds, defaults and
    descriptions; no other key allowed), with what each rule's ``schema`` adds to its key."""
    out = _refs(model_of(params, title, rules).model_json_schema(by_alias=True))
    for rule in rules:
        if rule.schema:
            prop = out["properties"][rule.key]
            if set(prop) & set(rule.schema):
                raise ValueError(f"internal: the rule on {rule.key!r} restates its schema")
            prop.update(_refs(dict(rule.schema)))
        if rule.across:
            out.setdefault("allOf", []).append(_refs(dict(rule.across)))
    return out  # type: ignore[no-any-return]


def _reason(p: Param, err: ErrorDetails, raw: Any) -> tuple[str, bool]:
    """The message of one pydantic error on parameter ``p`` (``raw``: the value given), and
    whether it concerns one element (so the path gets ``[i]``)."""
    kind, value = err["type"], err.get("input")
    if kind in _SHAPE_ERRORS:
        if p.kind == "vec":
            return f"{raw!r} is not a list of {p.size or 1} numbers (or one number)", False
        return f"{raw!r} is neither a number nor a [lo, hi] pair", False
    if kind == "range_order":
        ctx = err.get("ctx") or {}
        return f"range [{ctx['lo']:g}, {ctx['hi']:g}] has lo > hi", False
    # A vector's element is named even when one number stood for all; a range's is not.
    element = p.kind == "vec" or (p.kind == "range" and not _is_number(raw))
    if kind in _NUMBER_ERRORS:
        if p.kind == "int":
            return (f"{value!r} is not an integer (expected an integer in {p.range_text()})",
                    element)
        return f"{value!r} is not a number (expected a number in {p.range_text()})", element
    if kind == "finite_number":
        return f"{value!r} is not finite", element
    if kind in _BOUND_ERRORS:
        return f"{value!r} is out of range {p.range_text()}", element
    if kind == "bool_type":
        return f"{value!r} is not true or false", False
    if kind == "string_type" or (kind == "literal_error" and not isinstance(value, str)):
        return f"{value!r} is not a string", False
    if kind == "literal_error":
        return f"{value!r} is not {p.range_text()}{did_you_mean(value, p.choices or ())}", False
    return f"{value!r}: {err['msg']}", element


def _config_error(p: Param, err: ErrorDetails, raw: Any, where: str, file: str | None,
                  line: int | None, loc: tuple[Any, ...]) -> ConfigError:
    reason, element = _reason(p, err, raw)
    if element and loc and isinstance(loc[0], int):
        where = f"{where}[{loc[0]}]"
    return ConfigError(reason, file=file, line=line, field=where)


def _first(errors: list[ErrorDetails], order: dict[Any, int]) -> ErrorDetails:
    def rank(err: ErrorDetails) -> tuple[Any, ...]:
        loc = err["loc"]
        return (order.get(loc[0], len(order)) if loc else -1,
                tuple(x for x in loc[1:] if isinstance(x, int)))
    return min(errors, key=rank)


def check_value(p: Param, value: Any, where: str, file: str | None = None,
                line: int | None = None) -> Any:
    """One value of ``p`` validated (and normalised: floats, ints, tuples), or
    :class:`ConfigError` at ``where``."""
    try:
        return _adapter(p).validate_python(value)
    except ValidationError as exc:
        errors = exc.errors()
        err = min(errors, key=lambda e: tuple(x for x in e["loc"] if isinstance(x, int)))
        raise _config_error(p, err, value, where, file, line, err["loc"]) from None


def check_mapping(values: Mapping[Any, Any], params: Sequence[Param], where: str,
                  file: str | None, rules: Sequence[Rule] = ()) -> dict[str, Any]:
    """``values`` validated by the model of ``params`` and ``rules`` (see
    :func:`bt_assembly.config.check_params`)."""
    try:
        checked = model_of(params, rules=rules).model_validate(values)
    except ValidationError as exc:
        raise _mapping_error(exc.errors(), values, params, where, file) from None
    return {p.name: getattr(checked, f"p{i}") for i, p in enumerate(params)}


def _mapping_error(errors: list[ErrorDetails], values: Mapping[Any, Any],
                   params: Sequence[Param], where: str, file: str | None) -> ConfigError:
    unknown = [e for e in errors if e["type"] in ("extra_forbidden", "invalid_key")]
    if unknown:
        keys = list(values)

        def position(err: ErrorDetails) -> int:
            key = err["input"] if err["type"] == "invalid_key" else err["loc"][0]
            return next((i for i, k in enumerate(keys) if k == key and type(k) is type(key)),
                        len(keys))
        key = keys[min(position(e) for e in unknown)]
        names = [p.name for p in params]
        return ConfigError(f"unknown key {key!r}{did_you_mean(str(key), names)}", file=file,
                           line=line_of(values, key), field=where)
    broken = [e for e in errors if e["type"] == "rule"]
    if broken:  # the rules run only when every field is valid: this is the only error
        ctx = broken[0].get("ctx") or {}
        key = ctx["key"]
        return ConfigError(ctx["reason"], file=file, line=line_of(values, key),
                           field=f"{where}.{key}" if where else key)
    order = {p.name: i for i, p in enumerate(params)}
    err = _first(errors, order)
    name = err["loc"][0]
    p = params[order[name]]  # type: ignore[index]
    if err["type"] == "missing" and len(err["loc"]) == 1:
        return ConfigError(f"missing required key {p.name!r}", file=file,
                           line=getattr(values, "line", None), field=where or None)
    sub = f"{where}.{p.name}" if where else p.name
    return _config_error(p, err, values[p.name], sub, file, line_of(values, p.name),
                         tuple(err["loc"][1:]))


__all__ = ["annotation", "check_mapping", "check_value", "def_ref", "json_schema", "model_of"]
