"""Strict loading of configuration dataclasses from YAML.

Every configuration in ropeclean-drake is a dataclass. ``load_dataclass`` builds one from a
mapping (or a YAML file / string) and refuses unknown keys and values of the wrong type with a
message that names the offending key path, e.g. ``station.load_cell.noise_std: expected a
number, got 'abc'``. Drake's ``yaml_load_typed`` names unknown keys but not mistyped values,
hence this small loader.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import types
import typing
from pathlib import Path
from typing import Any, Union

import yaml


class ConfigError(ValueError):
    """A configuration value is missing, unknown or of the wrong type. The message is one line."""

    def __init__(self, message):
        super().__init__(" ".join(str(message).split()))


def yaml_problem(err: Exception) -> str:
    """A YAML parser error in one line: what is wrong and where (line and column, 1-based)."""
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    context = getattr(err, "context", None)
    return f"{where}{problem}" + (f" ({context})" if context else "")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin is Union or origin is types.UnionType:
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, path)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if errors else f"{path}: unexpected value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path}: must be one of {list(args)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        return load_dataclass(tp, value, path)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{path}: expected {len(args)} items, got {len(value)}")
            return tuple(_coerce(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        item = args[0] if args else Any
        out = [_coerce(v, item, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        kt, vt = args if args else (Any, Any)
        return {_coerce(k, kt, path): _coerce(v, vt, f"{path}.{k}") for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{path}: expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    return value


def load_typed(value: Any, tp: Any, path: str) -> Any:
    """``value`` checked and converted to the type ``tp`` (for example ``dict[str, SomeConfig]``),
    with the same errors as ``load_dataclass``, naming ``path``."""
    return _coerce(value, tp, path)


@functools.lru_cache(maxsize=256)
def _parsed(text: str):
    """``yaml.safe_load`` of ``text``, parsed once (a sweep loads the same few files per run)."""
    return yaml.safe_load(text)


@functools.lru_cache(maxsize=None)
def _hints(schema: type) -> dict:
    return typing.get_type_hints(schema)


def _mapping(data: Any, path: str) -> tuple[dict, str]:
    """(mapping, key path) of ``data``: a mapping, a YAML file's path or a YAML string."""
    if isinstance(data, Path) or (isinstance(data, str) and "\n" not in data
                                  and data.endswith((".yaml", ".yml"))):
        file = Path(data)
        if not file.is_file():
            raise ConfigError(f"{path}: no such file {str(file)!r}")
        data = file.read_text()
        path = f"{file.name}"
    if isinstance(data, str):
        try:
            data = copy.deepcopy(_parsed(data))   # the caller's to change
        except yaml.YAMLError as err:
            raise ConfigError(f"{path}: malformed YAML, {yaml_problem(err)}") from err
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of keys to values, got {data!r}")
    return data, path


def load_dataclass(schema: type, data: Any, path: str | None = None):
    """Build ``schema`` (a dataclass type) from ``data``.

    ``data`` may be a mapping, an instance of ``schema`` (returned as is), a path to a YAML
    file, or a YAML string. Keys missing from ``data`` keep the dataclass defaults.

    Raises
    ------
    ConfigError
        Naming the key path for an unknown key, a wrong type or malformed YAML.
    """
    path = path or _type_name(schema)
    if isinstance(data, schema):
        return data
    data, path = _mapping(data, path)
    hints = _hints(schema)
    fields = {f.name: f for f in dataclasses.fields(schema) if f.init}
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {unknown}; known keys are {sorted(fields)}")
    kwargs = {k: _coerce(v, hints[k], f"{path}.{k}") for k, v in data.items()}
    try:
        return schema(**kwargs)
    except TypeError as err:
        raise ConfigError(f"{path}: {err}") from err


def layered(base, overrides, path: str | None = None):
    """``base`` (a dataclass instance) with ``overrides`` laid over it, as Drake's
    ``yaml_load_typed(defaults=...)`` layers a YAML mapping over defaults: a field given as a mapping
    whose value in ``base`` is itself a dataclass is layered over that value; any other field given
    replaces it. ``overrides`` may be a mapping (or a YAML file or string, as ``load_dataclass``
    takes), an instance of ``base``'s type (it replaces ``base``) or None (``base`` itself). The
    result is checked as ``load_dataclass`` checks (``ConfigError`` naming the key path); ``base``
    is not changed."""
    schema = type(base)
    path = path or _type_name(schema)
    if overrides is None:
        return base
    if isinstance(overrides, schema):
        return overrides
    overrides, path = _mapping(overrides, path)
    hints = _hints(schema)
    fields = {f.name for f in dataclasses.fields(schema) if f.init}
    unknown = [k for k in overrides if k not in fields]
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {unknown}; known keys are {sorted(fields)}")
    changes = {}
    for key, value in overrides.items():
        current = getattr(base, key)
        if dataclasses.is_dataclass(current) and not isinstance(current, type) and isinstance(value, dict):
            changes[key] = layered(current, value, f"{path}.{key}")
        else:
            changes[key] = _coerce(value, hints[key], f"{path}.{key}")
    try:
        return dataclasses.replace(base, **changes)
    except TypeError as err:
        raise ConfigError(f"{path}: {err}") from err


def to_dict(obj) -> dict:
    """The dataclass ``obj`` as plain data (for writing YAML or logs)."""
    return dataclasses.asdict(obj)
