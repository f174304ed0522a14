"""Dataclass configs: load from YAML/dicts, validate, dump, print.

Every component has one config dataclass with the defaults; presets are YAML files in
configs/ that override some fields. One machinery checks every config dataclass:

- types come from the field annotations: bool (only true/false: the string 'false' is an
  error, not "on"), int (whole numbers only), float (finite numbers: nan and inf are
  errors), str, Literal[...], X | None, tuple[...] / list[...] of those, dict, and nested
  dataclasses (given as mappings);
- bounds are declared on the field: `field(default=..., metadata={"bounds": (lo, hi)})`,
  inclusive, None for an open side; on a tuple / list they apply to every element;
- unknown keys are errors.

Errors are `ConfigError` (a ValueError) naming the file (or other origin) and the dotted
key, e.g. `configs/t.yaml: car.keep_alive: expected a whole number, got 3.7`.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A bad config value; names where it came from and the dotted key."""

    def __init__(self, where: str, key: str, message: str):
        self.where, self.key = where, key
        super().__init__(f"{where}: {key}: {message}" if key else f"{where}: {message}")


_MISSING = object()


def _show(v) -> str:
    return f"{v!r} ({type(v).__name__})"


def _hints(cls) -> dict:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # noqa: BLE001 - unresolvable annotation: fall back to no checking of those
        return {}


def _check(t, v, where: str, key: str):
    """v converted to annotation t (list -> tuple, mapping -> dataclass, 3.0 -> 3 for int)
    or ConfigError."""
    if t is None or t is typing.Any:
        return v
    origin = typing.get_origin(t)
    args = typing.get_args(t)
    if origin is typing.Union or (types.UnionType is not None and isinstance(t, types.UnionType)):
        if v is None and type(None) in args:
            return None
        opts = [a for a in args if a is not type(None)]
        errs = []
        for a in opts:
            try:
                return _check(a, v, where, key)
            except ConfigError as e:
                errs.append(str(e).split(": ", 2)[-1])
        raise ConfigError(where, key, " or ".join(errs) if len(errs) > 1 else errs[0])
    if origin is typing.Literal:
        if v not in args or isinstance(v, bool) != any(isinstance(a, bool) for a in args if a == v):
            raise ConfigError(where, key, f"must be one of {list(args)}, got {_show(v)}")
        return v
    if dataclasses.is_dataclass(t):
        if isinstance(v, t):
            validate(v, where, key)
            return v
        if isinstance(v, dict):
            return from_dict(t, v, where, _prefix=key)
        raise ConfigError(where, key, f"expected a mapping of {t.__name__} fields, got {_show(v)}")
    if t is bool:
        if not isinstance(v, (bool, __import__("numpy").bool_)):
            raise ConfigError(where, key, f"expected true or false, got {_show(v)}")
        return bool(v)
    if t is int:
        if isinstance(v, bool) or not isinstance(v, (int, float)) and not _is_np_number(v):
            raise ConfigError(where, key, f"expected a whole number, got {_show(v)}")
        if isinstance(v, int):
            return v
        fv = float(v)
        if not math.isfinite(fv) or not fv.is_integer():
            raise ConfigError(where, key, f"expected a whole number, got {v!r}")
        return int(fv)
    if t is float:
        if isinstance(v, bool) or not (isinstance(v, (int, float)) or _is_np_number(v)):
            raise ConfigError(where, key, f"expected a number, got {_show(v)}")
        fv = float(v)
        if not math.isfinite(fv):
            raise ConfigError(where, key, f"expected a finite number, got {v!r}")
        return fv
    if t is str:
        if not isinstance(v, str):
            raise ConfigError(where, key, f"expected a string, got {_show(v)}")
        return v
    if t is Path:
        if not isinstance(v, (str, Path)):
            raise ConfigError(where, key, f"expected a path, got {_show(v)}")
        return Path(v)
    if origin in (tuple, list) or t in (tuple, list):
        if not isinstance(v, (list, tuple)):
            raise ConfigError(where, key, f"expected a list, got {_show(v)}")
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if len(v) != len(args):
                raise ConfigError(where, key, f"expected {len(args)} values, got {len(v)}: {list(v)!r}")
            items = [_check(a, x, where, f"{key}[{i}]") for i, (a, x) in enumerate(zip(args, v))]
        else:
            a = args[0] if args else None
            items = [_check(a, x, where, f"{key}[{i}]") for i, x in enumerate(v)]
        return tuple(items) if (origin is tuple or t is tuple) else list(items)
    if origin is dict or t is dict:
        if not isinstance(v, dict):
            raise ConfigError(where, key, f"expected a mapping, got {_show(v)}")
        return v
    return v  # other annotations (classes of their own): not checked here


def _is_np_number(v) -> bool:
    import numpy as np

    return isinstance(v, (np.integer, np.floating))


def _bounds(f: dataclasses.Field, v, where: str, key: str) -> None:
    b = f.metadata.get("bounds") if f.metadata else None
    if b is None or v is None:
        return
    lo, hi = b
    vals = v if isinstance(v, (list, tuple)) else [v]
    for x in vals:
        if isinstance(x, (list, tuple)):
            continue
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            continue
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
            raise ConfigError(where, key, f"must be in {rng}, got {x!r}")


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def from_dict(cls, data: dict | None, where: str = "config", _prefix: str = ""):
    """Build dataclass `cls` from a mapping, checking every given value against the field's
    type and bounds (see the module docstring) and recursing into nested dataclasses."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(where, _prefix, f"expected a mapping of {cls.__name__} fields, got {_show(data)}")
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(str(k) for k in set(data) - set(fields))
    if unknown:
        raise ConfigError(where, _prefix, f"unknown key(s) {unknown} for {cls.__name__}; known: {sorted(fields)}")
    kwargs = {}
    for name, f in fields.items():
        if name not in data:
            continue
        key = _join(_prefix, name)
        v = _check(hints.get(name), data[name], where, key)
        _bounds(f, v, where, key)
        kwargs[name] = v
    try:
        obj = cls(**kwargs)
    except (TypeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(where, _prefix, f"invalid {cls.__name__}: {e}") from None
    validate(obj, where, _prefix, _given=set(kwargs))
    return obj


def validate(obj, where: str = "config", _prefix: str = "", _given: set | None = None):
    """Check every field of a config dataclass instance (types and bounds, recursively);
    returns obj. For configs built in code (e.g. from command-line options)."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        key = _join(_prefix, f.name)
        v = getattr(obj, f.name)
        if _given is None or f.name not in _given:
            if dataclasses.is_dataclass(v) and not isinstance(v, type):
                validate(v, where, key)
            else:
                _check(hints.get(f.name), v, where, key)
        _bounds(f, v, where, key)
    return obj


def load(cls, path=None, overrides: dict | None = None):
    """Defaults <- YAML file (if given) <- overrides."""
    data: dict = {}
    if path is not None:
        p = Path(path)
        try:
            loaded = yaml.safe_load(p.read_text()) or {}
        except OSError as e:
            raise ValueError(f"{p}: cannot read config: {e.strerror}") from None
        except yaml.YAMLError as e:
            raise ValueError(f"{p}: invalid YAML: {e}") from None
        if not isinstance(loaded, dict):
            raise ValueError(f"{p}: top level must be a mapping")
        data.update(loaded)
    if overrides:
        data = _deep_update(data, overrides)
    return from_dict(cls, data, str(path) if path else cls.__name__)


def _deep_update(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _deep_update(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def to_dict(cfg) -> dict:
    def conv(v):
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, list):
            return [conv(x) for x in v]
        if isinstance(v, Path):
            return str(v)
        return v
    return conv(dataclasses.asdict(cfg))


def dump_yaml(cfg) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)
