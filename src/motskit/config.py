"""Dataclass configs: load from YAML/dicts (unknown keys are errors), dump, print.

Every component has one config dataclass with the defaults; presets are YAML files in
configs/ that override some fields.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import yaml


def from_dict(cls, data: dict | None, where: str = "config"):
    """Build dataclass `cls` from a dict, recursing into nested dataclass fields."""
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown} for {cls.__name__}; known: {sorted(names)}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        v = data[f.name]
        t = hints.get(f.name)
        if dataclasses.is_dataclass(t) and isinstance(v, dict):
            v = from_dict(t, v, f"{where}.{f.name}")
        elif isinstance(v, list) and typing.get_origin(t) is tuple:
            v = tuple(tuple(x) if isinstance(x, list) else x for x in v)
        kwargs[f.name] = v
    return cls(**kwargs)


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
        return v
    return conv(dataclasses.asdict(cfg))


def dump_yaml(cfg) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)
