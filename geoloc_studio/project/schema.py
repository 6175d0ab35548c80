"""Typed records validated from TOML and typed-in text: the machinery under ``model.py``.

The project file's schema needs a small part of pydantic: typed fields with defaults, length
limits, field and model validators, unknown keys refused, every problem reported at once with
its location, validated assignment, and dumps that leave out what the file did not set. pydantic
itself cost 0.13-0.17 s of CPU to import and to build the eleven classes' validators, at every
start of the app and of every CLI command: a quarter of the app's first start (issue 15). This
module is that part, in plain Python, with pydantic's lax coercions (``"1.5"`` is a number,
``5.0`` an integer, ``"yes"`` true), error types and wording, so that ``project.py``, the CLI and
the settings form turn its errors into the same sentences. ``tests/test_project_schema.py``
holds it to pydantic's behaviour on the same values.

The field types it knows: ``str``, ``int``, ``float``, ``bool``, ``datetime``, ``Literal[...]``,
``list[T]``, ``dict[K, V]``, unions (``T | None``; ``float | int | str`` keeps each value's
type), and models. Defaults are not validated, as in pydantic.
"""

from __future__ import annotations

import copy
import math
import operator
import re
import types
import typing
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

_MISSING: Any = object()
_FAIL: Any = object()  # a value that did not validate (its errors are in the list)


class ValidationError(ValueError):
    """Every problem found in one validation; :meth:`errors` lists them as pydantic does (dicts
    with ``type``, ``loc``, ``msg`` and ``input``)."""

    def __init__(self, title: str, errors: list[dict]):
        self.title = title
        self._errors = errors
        super().__init__(self._text())

    def __reduce__(self):  # (an error raised in a Dask worker comes back pickled)
        return type(self), (self.title, self._errors)

    def errors(self) -> list[dict]:
        return [dict(e) for e in self._errors]

    def error_count(self) -> int:
        return len(self._errors)

    def _text(self) -> str:
        n = len(self._errors)
        lines = [f"{n} validation error{'' if n == 1 else 's'} for {self.title}"]
        for e in self._errors:
            if e["loc"]:
                lines.append(".".join(str(part) for part in e["loc"]))
            lines.append(f"  {e['msg']} [type={e['type']}, input_value={e['input']!r}, "
                         f"input_type={type(e['input']).__name__}]")
        return "\n".join(lines)


def _err(errors: list[dict], kind: str, loc: tuple, msg: str, value: Any) -> Any:
    errors.append({"type": kind, "loc": loc, "msg": msg, "input": value})
    return _FAIL


class FieldInfo:
    """A field's default and limits; after the class is first used, its type (``annotation``)."""

    def __init__(self, default: Any = _MISSING, default_factory: typing.Callable[[], Any] | None = None,
                 min_length: int | None = None, max_length: int | None = None):
        self.default = default
        self.default_factory = default_factory
        self.min_length = min_length
        self.max_length = max_length
        self.annotation: Any = None

    def is_required(self) -> bool:
        return self.default is _MISSING and self.default_factory is None

    def get_default(self) -> Any:
        return self.default_factory() if self.default_factory is not None else self.default


def Field(default: Any = _MISSING, *, default_factory: typing.Callable[[], Any] | None = None,
          min_length: int | None = None, max_length: int | None = None) -> Any:
    return FieldInfo(default, default_factory, min_length, max_length)


def ConfigDict(**options: Any) -> dict:
    unknown = set(options) - {"extra", "validate_assignment"}
    if unknown:
        raise TypeError(f"unsupported model options {sorted(unknown)}")
    return options


@dataclass(frozen=True)
class ValidationInfo:
    """What a field validator that takes a third argument is told: the caller's ``context``."""

    context: dict | None
    field_name: str


class _FieldValidator:
    def __init__(self, func: typing.Callable, fields: tuple[str, ...]):
        self.func = func
        self.fields = fields
        self.takes_info = func.__code__.co_argcount == 3  # (cls, value, info)


class _ModelValidator:
    def __init__(self, func: typing.Callable):
        self.func = func


def field_validator(*fields: str) -> typing.Callable:
    """Check (and return) a field's value after its type has been checked; a ValueError is the
    field's error. Decorates a classmethod ``(cls, value)`` or ``(cls, value, info)``."""

    def mark(method: Any) -> _FieldValidator:
        return _FieldValidator(method.__func__ if isinstance(method, classmethod) else method, fields)

    return mark


def model_validator(*, mode: str) -> typing.Callable:
    """Check the whole record once every field is valid (``mode="after"``, the only mode)."""
    if mode != "after":
        raise TypeError(f"model_validator mode {mode!r}: only 'after' is supported")
    return _ModelValidator


# ---------------------------------------------------------------- coercion, one function per type
# Each takes (value, loc, errors, context) and returns the value of the field's type, or _FAIL
# with its errors appended. The messages are pydantic's (lax mode, Python input).

def _str(v, loc, errors, ctx):
    if isinstance(v, str):
        return v if type(v) is str else str.__str__(v)
    if isinstance(v, bytes | bytearray):
        try:
            return bytes(v).decode("utf-8")
        except UnicodeDecodeError:
            return _err(errors, "string_unicode", loc, "Input should be a valid string, unable to parse raw data as a "
                        "unicode string", v)
    return _err(errors, "string_type", loc, "Input should be a valid string", v)


def _float(v, loc, errors, ctx):
    if isinstance(v, float):
        return v if type(v) is float else float(v)
    if isinstance(v, str):
        try:
            if "_" in v:  # Python's float() takes "1_000", pydantic does not
                raise ValueError(v)
            return float(v.strip())
        except ValueError:
            return _err(errors, "float_parsing", loc, "Input should be a valid number, unable to parse string as a number",
                        v)
    if not isinstance(v, bytes | bytearray) and hasattr(v, "__float__"):  # int, bool, numpy scalars, Decimal
        return float(v)
    return _err(errors, "float_type", loc, "Input should be a valid number", v)


def _int_from_number(v: float, loc, errors):
    if not math.isfinite(v):
        return _err(errors, "finite_number", loc, "Input should be a finite number", v)
    if v != int(v):
        return _err(errors, "int_from_float", loc, "Input should be a valid integer, got a number with a fractional part",
                    v)
    return int(v)


_INTEGER = re.compile(r"([+-]?\d+)(\.0*)?")


def _int(v, loc, errors, ctx):
    if isinstance(v, int):
        return v if type(v) is int else int(v)
    if isinstance(v, float):
        return _int_from_number(v, loc, errors)
    if isinstance(v, str):
        digits = _INTEGER.fullmatch(v.strip())  # "4", " 4 ", "3.0"; not "3.5", "1e3" or "1_000"
        if digits:
            return int(digits.group(1))
        return _err(errors, "int_parsing", loc, "Input should be a valid integer, unable to parse string as an integer", v)
    if hasattr(v, "__index__"):  # numpy integers
        return operator.index(v)
    if not isinstance(v, bytes | bytearray) and hasattr(v, "__float__"):
        return _int_from_number(float(v), loc, errors)
    return _err(errors, "int_type", loc, "Input should be a valid integer", v)


_TRUE = frozenset({"1", "on", "t", "true", "y", "yes"})
_FALSE = frozenset({"0", "off", "f", "false", "n", "no"})


def _bool(v, loc, errors, ctx):
    if isinstance(v, bool):
        return v
    if isinstance(v, int | float) and v in (0, 1):
        return v == 1
    if isinstance(v, str) and v.strip().lower() in _TRUE | _FALSE:
        return v.strip().lower() in _TRUE
    if isinstance(v, int | str) or (isinstance(v, float) and math.isfinite(v) and v == int(v)):
        return _err(errors, "bool_parsing", loc, "Input should be a valid boolean, unable to interpret input", v)
    return _err(errors, "bool_type", loc, "Input should be a valid boolean", v)


_NUMBER = re.compile(r"[+-]?\d+(\.\d*)?")


def _datetime_from_number(v: float, loc, errors):
    # pydantic reads a number as unix time, in seconds, or in milliseconds when it is large
    if math.isnan(v):
        return _err(errors, "datetime_parsing", loc, "Input should be a valid datetime, NaN values not permitted", v)
    try:
        return datetime.fromtimestamp(v / 1000 if abs(v) > 2e10 else v, UTC)
    except (OverflowError, OSError, ValueError):
        when = "before 0000" if v < 0 else "after 9999"
        return _err(errors, "datetime_parsing", loc,
                    f"Input should be a valid datetime, dates {when} are not supported as unix timestamps", v)


def _datetime(v, loc, errors, ctx):
    if isinstance(v, datetime):
        return v
    if isinstance(v, int | float) and not isinstance(v, bool):
        return _datetime_from_number(float(v), loc, errors)
    if isinstance(v, str):
        if _NUMBER.fullmatch(v):
            return _datetime_from_number(float(v), loc, errors)
        try:
            return datetime.fromisoformat(v)
        except ValueError:
            reason = "input is too short" if len(v) < 10 else "input is not an ISO 8601 date and time"
            return _err(errors, "datetime_from_date_parsing", loc, f"Input should be a valid datetime or date, {reason}", v)
    return _err(errors, "datetime_type", loc, "Input should be a valid datetime", v)


def _none(v, loc, errors, ctx):
    return None if v is None else _err(errors, "none_required", loc, "Input should be None", v)


_SCALARS = {str: _str, float: _float, int: _int, bool: _bool, datetime: _datetime, type(None): _none}


def _literal(choices: tuple):
    words = [repr(c) for c in choices]
    expected = words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"

    def check(v, loc, errors, ctx):
        for c in choices:
            if isinstance(v, type(c)) and v == c:
                return c
        return _err(errors, "literal_error", loc, f"Input should be {expected}", v)

    return check


def _optional(inner):
    def check(v, loc, errors, ctx):
        return None if v is None else inner(v, loc, errors, ctx)

    return check


def _union(members: tuple):
    checks = [(t, _compile(t)) for t in members]

    def check(v, loc, errors, ctx):
        for t, _ in checks:  # an exact type first: 1 stays an int in float | int | str
            if type(v) is t:
                return v
        tried: list[dict] = []
        for t, c in checks:
            out = c(v, (*loc, getattr(t, "__name__", str(t))), tried, ctx)
            if out is not _FAIL:
                return out
        errors.extend(tried)
        return _FAIL

    return check


def _list(item):
    def check(v, loc, errors, ctx):
        if not isinstance(v, list | tuple | set | frozenset):
            return _err(errors, "list_type", loc, "Input should be a valid list", v)
        out = [item(x, (*loc, i), errors, ctx) for i, x in enumerate(v)]
        return _FAIL if any(x is _FAIL for x in out) else out

    return check


def _dict(key, value):
    def check(v, loc, errors, ctx):
        if not isinstance(v, dict):
            return _err(errors, "dict_type", loc, "Input should be a valid dictionary", v)
        out = {}
        for k, x in v.items():
            kk = key(k, (*loc, k, "[key]"), errors, ctx)
            out[kk] = value(x, (*loc, k), errors, ctx)
        return _FAIL if _FAIL in out or any(x is _FAIL for x in out.values()) else out

    return check


def _model(cls: type[BaseModel]):
    def check(v, loc, errors, ctx):
        return cls._validate(v, loc, errors, ctx)

    return check


def _compile(tp: Any):
    if tp in _SCALARS:
        return _SCALARS[tp]
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return _model(tp)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Literal:
        return _literal(args)
    if origin in (types.UnionType, typing.Union):
        rest = tuple(a for a in args if a is not type(None))
        if len(rest) < len(args):
            return _optional(_compile(rest[0]) if len(rest) == 1 else _union(rest))
        return _union(args)
    if origin is list:
        return _list(_compile(args[0]))
    if origin is dict:
        return _dict(_compile(args[0]), _compile(args[1]))
    raise TypeError(f"unsupported field type {tp!r}")


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _limits(info: FieldInfo, v, loc, errors):
    """pydantic's min_length / max_length on a string or a list."""
    if v is None or (info.min_length is None and info.max_length is None):
        return v
    n = len(v)
    if isinstance(v, str):
        kind, what, noun, after = "string_", "String", "character", ""
    else:
        kind, what, noun, after = "", "List", "item", f" after validation, not {n}"
    if info.min_length is not None and n < info.min_length:
        msg = f"{what} should have at least {_plural(info.min_length, noun)}{after}"
        return _err(errors, f"{kind}too_short", loc, msg, v)
    if info.max_length is not None and n > info.max_length:
        msg = f"{what} should have at most {_plural(info.max_length, noun)}{after}"
        return _err(errors, f"{kind}too_long", loc, msg, v)
    return v


class _Field:
    """A field as validation uses it: its type's check, its limits, then its validators."""

    def __init__(self, cls: type, name: str, info: FieldInfo, validators: list[_FieldValidator]):
        self.cls, self.name, self.info = cls, name, info
        self.check = _compile(info.annotation)
        self.validators = validators
        self.json_float = info.annotation is float  # pydantic's JSON dump writes a float field's int as a float

    def validate(self, v, loc, errors, ctx):
        out = self.check(v, loc, errors, ctx)
        if out is _FAIL:
            return _FAIL
        out = _limits(self.info, out, loc, errors)
        if out is _FAIL:
            return _FAIL
        for fv in self.validators:
            try:
                out = fv.func(self.cls, out, ValidationInfo(ctx, self.name)) if fv.takes_info else fv.func(self.cls, out)
            except ValueError as exc:
                return _err(errors, "value_error", loc, f"Value error, {exc}", out)
            except AssertionError as exc:
                return _err(errors, "assertion_error", loc, f"Assertion failed, {exc}", out)
        return out


class _Schema:
    def __init__(self, cls: type):
        hints = typing.get_type_hints(cls)
        self.fields: dict[str, _Field] = {}
        for name, info in cls.__field_infos__.items():
            info.annotation = hints[name]
            validators = [fv for fv in cls.__field_validators__ if name in fv.fields]
            self.fields[name] = _Field(cls, name, info, validators)
        unknown = {n for fv in cls.__field_validators__ for n in fv.fields} - set(self.fields)
        if unknown:
            raise TypeError(f"{cls.__name__}: validators for unknown field(s) {sorted(unknown)}")
        self.model_validators = cls.__model_validators__
        self.forbid_extra = cls.model_config.get("extra") == "forbid"
        self.validate_assignment = bool(cls.model_config.get("validate_assignment"))


class ModelMeta(type):
    """Collects a model class's fields (annotated names), validators and options."""

    def __new__(mcls, name: str, bases: tuple, ns: dict, **kw):
        infos: dict[str, FieldInfo] = {}
        field_validators: list[_FieldValidator] = []
        model_validators: list[typing.Callable] = []
        config: dict = {}
        for base in reversed(bases):
            infos |= getattr(base, "__field_infos__", {})
            field_validators += getattr(base, "__field_validators__", [])
            model_validators += getattr(base, "__model_validators__", [])
            config |= getattr(base, "model_config", {})
        config |= ns.get("model_config", {})
        for key, value in list(ns.items()):
            if isinstance(value, _FieldValidator):
                field_validators.append(value)
                ns[key] = classmethod(value.func)
            elif isinstance(value, _ModelValidator):
                model_validators.append(value.func)
                ns[key] = value.func
        for field in ns.get("__annotations__", {}):
            if field.startswith("_") or field == "model_config":
                continue
            value = ns.pop(field, _MISSING)
            infos[field] = value if isinstance(value, FieldInfo) else FieldInfo(value)
        ns.update(__field_infos__=infos, __field_validators__=field_validators,
                  __model_validators__=model_validators, model_config=config, __schema__=None)
        return super().__new__(mcls, name, bases, ns, **kw)

    def _schema(cls) -> _Schema:
        # Built at first use, when every class the annotations name exists.
        schema = cls.__dict__["__schema__"]
        if schema is None:
            schema = _Schema(cls)
            type.__setattr__(cls, "__schema__", schema)
        return schema

    @property
    def model_fields(cls) -> dict[str, FieldInfo]:
        return {name: f.info for name, f in cls._schema().fields.items()}


class BaseModel(metaclass=ModelMeta):
    """A record whose fields are checked when it is made, validated or assigned (pydantic's
    ``BaseModel`` for the subset above)."""

    __slots__ = ("__dict__", "__model_fields_set__")
    __hash__ = None  # mutable, compared by value: not a dict key (as pydantic's)

    def __init__(self, /, **data: Any):
        errors: list[dict] = []
        made = type(self)._validate(data, (), errors, None)
        if errors:
            raise ValidationError(type(self).__name__, errors)
        object.__setattr__(self, "__dict__", made.__dict__)
        object.__setattr__(self, "__model_fields_set__", made.__model_fields_set__)

    @classmethod
    def model_validate(cls, obj: Any, *, context: dict | None = None):
        errors: list[dict] = []
        made = cls._validate(obj, (), errors, context)
        if errors:
            raise ValidationError(cls.__name__, errors)
        return made

    @classmethod
    def _validate(cls, data: Any, loc: tuple, errors: list[dict], ctx: dict | None):
        if isinstance(data, cls):
            return data
        if not isinstance(data, dict):
            return _err(errors, "model_type", loc, f"Input should be a valid dictionary or instance of {cls.__name__}",
                        data)
        schema = cls._schema()
        before = len(errors)
        values, given = {}, set()
        for name, field in schema.fields.items():
            if name in data:
                values[name] = field.validate(data[name], (*loc, name), errors, ctx)
                given.add(name)
            elif field.info.is_required():
                _err(errors, "missing", (*loc, name), "Field required", data)
            else:
                values[name] = field.info.get_default()
        if schema.forbid_extra:
            for key in data:
                if key not in schema.fields:
                    _err(errors, "extra_forbidden", (*loc, key), "Extra inputs are not permitted", data[key])
        if len(errors) > before:
            return _FAIL
        made = cls.__new__(cls)
        object.__setattr__(made, "__dict__", values)
        object.__setattr__(made, "__model_fields_set__", given)
        for check in schema.model_validators:
            try:
                check(made)
            except ValueError as exc:
                return _err(errors, "value_error", loc, f"Value error, {exc}", data)
        return made

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "__model_fields_set__":  # (copy and pickle restore it)
            object.__setattr__(self, name, value)
            return
        schema = type(self)._schema()
        field = schema.fields.get(name)
        title = type(self).__name__
        if field is None:
            raise ValidationError(title, [{"type": "no_such_attribute", "loc": (name,),
                                           "msg": f"Object has no attribute '{name}'", "input": value}])
        if schema.validate_assignment:
            errors: list[dict] = []
            value = field.validate(value, (name,), errors, None)
            if errors:
                raise ValidationError(title, errors)
        old = self.__dict__[name]
        self.__dict__[name] = value
        for check in schema.model_validators:
            try:
                check(self)
            except ValueError as exc:
                self.__dict__[name] = old
                raise ValidationError(title, [{"type": "value_error", "loc": (), "msg": f"Value error, {exc}",
                                               "input": value}]) from None
        self.__model_fields_set__.add(name)

    @property
    def model_fields_set(self) -> set[str]:
        return self.__model_fields_set__

    def model_dump(self, *, mode: str = "python", exclude_none: bool = False, exclude_unset: bool = False) -> dict:
        """The fields as plain data (``mode="json"``: datetimes as ISO 8601 text, ``Z`` for UTC);
        ``exclude_unset``: only what was given or assigned, at every level."""
        if mode not in ("python", "json"):
            raise ValueError(f"mode must be 'python' or 'json', not {mode!r}")
        return _dump_model(self, mode == "json", exclude_none, exclude_unset)

    def model_copy(self, *, update: dict | None = None, deep: bool = False):
        """A copy (``deep``: of the values too) with ``update``'s values set as given (not validated)."""
        made = type(self).__new__(type(self))
        values = copy.deepcopy(self.__dict__) if deep else dict(self.__dict__)
        given = set(self.__model_fields_set__)
        if update:
            values.update(update)
            given |= set(update)
        object.__setattr__(made, "__dict__", values)
        object.__setattr__(made, "__model_fields_set__", given)
        return made

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BaseModel):
            return NotImplemented
        return type(self) is type(other) and self.__dict__ == other.__dict__

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in self.__dict__.items())})"


def _dump_model(model: BaseModel, json: bool, exclude_none: bool, exclude_unset: bool) -> dict:
    out = {}
    for name, field in type(model)._schema().fields.items():
        if exclude_unset and name not in model.__model_fields_set__:
            continue
        v = model.__dict__[name]
        if exclude_none and v is None:
            continue
        if json and field.json_float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        out[name] = _dump_value(v, json, exclude_none, exclude_unset)
    return out


def _dump_value(v: Any, json: bool, exclude_none: bool, exclude_unset: bool) -> Any:
    if isinstance(v, BaseModel):
        return _dump_model(v, json, exclude_none, exclude_unset)
    if isinstance(v, list | tuple):
        items = [_dump_value(x, json, exclude_none, exclude_unset) for x in v]
        return items if json or isinstance(v, list) else tuple(items)
    if isinstance(v, dict):
        return {k: _dump_value(x, json, exclude_none, exclude_unset) for k, x in v.items()}
    if json and isinstance(v, datetime):
        text = v.isoformat()
        return text.removesuffix("+00:00") + "Z" if v.utcoffset() is not None and not v.utcoffset() else text
    return v
