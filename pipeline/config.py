"""Typed stage configs: one frozen dataclass per params section, unknown keys fail loudly.

:func:`load_config` builds such a dataclass from a params section, strictly, from the fields'
type annotations; ranges and cross-field checks belong in the dataclass's ``__post_init__``.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def check_keys(
    values: Mapping, known: Iterable[str], section: str, *, kind: str = "params"
) -> None:
    """Raise ValueError naming ``section`` (a section of ``kind``) if ``values`` has keys
    outside ``known``."""
    known = set(known)
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(
            f"unknown keys in {kind} '{section}': {', '.join(unknown)} "
            f"(known: {', '.join(sorted(known))})"
        )


def check_fields(cls: type, values: Mapping, section: str, *, kind: str = "params") -> None:
    """:func:`check_keys` against the fields of the dataclass ``cls``."""
    check_keys(values, (f.name for f in dataclasses.fields(cls)), section, kind=kind)


@dataclasses.dataclass(frozen=True)
class _Options:
    kind: str
    numbers_from_strings: bool


def load_config(
    cls: type[T],
    values: Mapping,
    section: str,
    *,
    kind: str = "params",
    numbers_from_strings: bool = True,
) -> T:
    """The dataclass ``cls`` from the params section ``values``, checked against the fields'
    annotations; a missing key takes the field's default (a field without one is required).

    ``int``: an int; ``float``: an int, a float, or (``numbers_from_strings``) a string that
    parses as one (PyYAML reads ``1e-3``, without a dot, as a string); ``bool``: true or false
    only; ``str``: a string; ``tuple[X, ...]`` and ``tuple[X, Y]``: a list (of that length) of
    such items; ``dict``: a mapping, passed through; ``Literal[...]``: one of its values;
    ``X | Y``: the first that fits (``None`` for ``None``); a dataclass: a mapping, loaded
    alike. ValueError naming ``section`` (of ``kind``: "params", "manifest"...) and the field
    on an unknown or missing key or a value that fits no annotation.
    """
    return _load(cls, values, section, _Options(kind, numbers_from_strings))


def _load(cls: type[T], values: Mapping, section: str, options: _Options) -> T:
    if not isinstance(values, Mapping):
        raise ValueError(f"{options.kind} '{section}' must be a mapping, got {values!r}")
    check_fields(cls, values, section, kind=options.kind)
    missing = [
        f.name
        for f in dataclasses.fields(cls)
        if f.init
        and f.name not in values
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ValueError(f"{options.kind} '{section}' lacks the key(s) {', '.join(missing)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.init and f.name in values:
            try:
                kwargs[f.name] = _convert(
                    hints[f.name], values[f.name], f"{section} {f.name}", options
                )
            except _MismatchError as error:
                raise ValueError(str(error)) from None
    return cls(**kwargs)


class _MismatchError(Exception):
    """A value does not fit an annotation: ``"<where> must be <expected>, got <value>"``."""


def _convert(annotation: Any, value: Any, where: str, options: _Options) -> Any:
    """``value`` as ``annotation``; :class:`_MismatchError` where it does not fit."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in args:
            try:
                return _convert(option, value, where, options)
            except _MismatchError:
                continue
        raise _MismatchError(f"{where} must be {_expected(annotation)}, got {value!r}")
    if origin is tuple:
        return _tuple(args, value, where, options)
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, Mapping):
            raise _MismatchError(f"{where} must be {_expected(annotation)}, got {value!r}")
        return _load(annotation, value, ".".join(where.rsplit(" ", 1)), options)
    if not _fits(annotation, value, options.numbers_from_strings):
        raise _MismatchError(f"{where} must be {_expected(annotation)}, got {value!r}")
    if annotation is float:
        return float(value)
    return value


def _tuple(args: tuple, value: Any, where: str, options: _Options) -> tuple:
    """A list or tuple -> a tuple of items converted by ``args`` (``(X, ...)`` or fixed)."""
    variadic = len(args) == 2 and args[1] is Ellipsis
    if not isinstance(value, list | tuple) or not (variadic or len(value) == len(args)):
        raise _MismatchError(f"{where} must be {_expected(tuple[args])}, got {value!r}")
    items = [args[0]] * len(value) if variadic else args
    return tuple(
        _convert(a, v, f"{where}[{i}]", options)
        for i, (a, v) in enumerate(zip(items, value, strict=True))
    )


def _fits(annotation: Any, value: Any, numbers_from_strings: bool) -> bool:
    """Whether ``value`` is a params value of the plain (not union or tuple) ``annotation``."""
    if annotation is Any:
        return True
    if annotation is type(None):
        return value is None
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation is float:
        if isinstance(value, str):
            return numbers_from_strings and _parses_as_float(value)
        return isinstance(value, int | float) and not isinstance(value, bool)
    if annotation is str:
        return isinstance(value, str)
    if annotation is dict or typing.get_origin(annotation) is dict:
        return isinstance(value, dict)
    if typing.get_origin(annotation) is typing.Literal:
        return any(type(value) is type(v) and value == v for v in typing.get_args(annotation))
    raise TypeError(f"load_config does not support the annotation {annotation!r}")


def _parses_as_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


_EXPECTED = {
    bool: "true or false",
    int: "an integer",
    float: "a number",
    str: "a string",
    dict: "a mapping",
    type(None): "null",
}
_PLURAL = {int: "integers", float: "numbers", str: "strings", bool: "booleans"}


def _expected(annotation: Any) -> str:
    """What ``annotation`` asks of a params value, in words ("a number or null")."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_expected(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_PLURAL.get(args[0], 'items')}"
        same = len(set(args)) == 1
        return f"a list of {len(args)} {_PLURAL.get(args[0], 'items') if same else 'items'}"
    if origin is typing.Literal:
        return f"one of {args!r}"
    if origin is dict or dataclasses.is_dataclass(annotation):
        return "a mapping"
    return _EXPECTED.get(annotation, repr(annotation))
