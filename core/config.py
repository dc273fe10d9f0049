"""YAML configs mapped onto dataclasses: an unknown or misspelled key is an error, a missing
required key is an error, values are checked against the field's type, and a field typed
``Literal[...]`` accepts only its listed values. A dataclass may check more in ``__post_init__``,
raising ConfigError("key: what is wrong").

    cfg = load_config(path, TrainConfig)      # TrainConfig is a (nested) dataclass
    config_to_dict(cfg)                       # the resolved config, for checkpoints and manifests
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any, TypeVar

from imuedge.core.errors import ConfigError

T = TypeVar("T")


def check_number(key: str, value: Any, low: float = 0.0, above: bool = True, high: float | None = None,
                 allow_none: bool = True) -> None:
    """``value`` a finite number > ``low`` (≥ with ``above=False``), < ``high`` if given; None only where allowed.
    For ``__post_init__`` checks: the message names the key, the value and the allowed range."""
    if value is None and allow_none:
        return
    ok = (not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
          and (value > low if above else value >= low) and (high is None or value < high))
    if not ok:
        bound = f"{'>' if above else '≥'} {low:g}" + (f" and < {high:g}" if high is not None else "")
        raise ConfigError(f"{key}: {value!r}, expected a finite number {bound}")


def _choice(value: Any, allowed: tuple, where: str) -> Any:
    """A field with a fixed set of values (``typing.Literal``). YAML 1.1 reads unquoted on/off as
    booleans, so True/False are taken as "on"/"off" where those are the allowed values."""
    if isinstance(value, bool) and {"on", "off"} <= set(allowed):
        value = "on" if value else "off"
    if isinstance(value, bool) or value not in allowed:
        raise ConfigError(f"{where}: {value!r} is not one of the allowed values {list(allowed)}")
    return value


def _coerce(value: Any, hint: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is typing.Literal:
        return _choice(value, args, where)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping for {hint.__name__}, got {type(value).__name__}")
        return from_dict(hint, value, where)
    if origin is typing.Union:
        if value is None and type(None) in args:
            return None
        for arg in (a for a in args if a is not type(None)):
            return _coerce(value, arg, where)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__}")
        item = args[0] if args else Any
        items = [_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if hint is float and isinstance(value, str):
        # PyYAML (YAML 1.1) reads 1.0e6 and 1e-3 — without a sign or dot in the exponent form — as strings.
        try:
            return float(value)
        except ValueError:
            pass
    if hint in (int, float, str, bool) and type(value) is not hint:
        raise ConfigError(f"{where}: expected {hint.__name__}, got {value!r}")
    return value


def from_dict(cls: type[T], data: dict[str, Any], where: str = "config") -> T:
    """Build dataclass ``cls`` from ``data``; ConfigError names the key path of any defect."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(fields)}")
    kwargs = {}
    for name, field in fields.items():
        if name in data:
            kwargs[name] = _coerce(data[name], hints[name], f"{where}.{name}")
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where}: required key {name!r} is missing")
    try:
        return cls(**kwargs)
    except ConfigError as exc:  # a dataclass's own checks (__post_init__) name the key; add where it sits
        raise ConfigError(f"{where}.{exc}") from None


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """The top-level mapping of a YAML file (ConfigError if missing, invalid or not a mapping)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``section.key=value`` overrides (value parsed as YAML) to a nested mapping, in place.

    A misspelled key is still caught: the dataclass loader rejects keys it does not know.
    """
    import yaml

    for item in overrides:
        key_path, sep, raw = item.partition("=")
        if not sep:
            raise ConfigError(f"override {item!r}: expected section.key=value")
        node = data
        *parents, leaf = key_path.split(".")
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r}: {part!r} is not a section")
        node[leaf] = yaml.safe_load(raw)
    return data


def load_config(path: str | Path, cls: type[T], overrides: list[str] | None = None) -> T:
    """Read a YAML file onto dataclass ``cls``, after optional ``section.key=value`` overrides."""
    data = apply_overrides(read_yaml_mapping(path), overrides or [])
    return from_dict(cls, data, where=str(path))


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """The resolved config as plain data (JSON/YAML-ready)."""
    return dataclasses.asdict(cfg)
