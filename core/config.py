"""Our files mapped onto dataclasses — YAML configs, the model directory's manifest, the checkpoint's description:
an unknown or misspelled key is an error, a missing required key is an error, values are checked against the
field's type (nested dataclasses, lists, tuples, ``dict[str, X]``, Enums, unions tried in order), and a field
typed ``Literal[...]`` accepts only its listed values. A dataclass may check more in ``__post_init__``, raising
the caller's error class ("key: what is wrong"). Each file's reader passes its own error class (ConfigError for
configs, ModelError for a model directory), so a defect reads as what it is.

    cfg = load_config(path, TrainConfig)                # TrainConfig is a (nested) dataclass
    manifest = from_dict(Manifest, data, where, ModelError)
    config_to_dict(cfg)                                 # the resolved config, for checkpoints and manifests
    to_plain_data(manifest)                             # JSON-ready: Enums by value, tuples as lists
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from enum import Enum
from pathlib import Path
from typing import Any, TypeVar

from imuedge.core.errors import ConfigError, ImuedgeError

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


OMIT_IF_NONE = {"omit_if_none": True}  # field metadata: ``to_plain_data`` leaves the key out while the value is None


def file_key(key: str) -> dict[str, str]:
    """Field metadata: the field is written ``key`` in the file (a Python keyword such as ``class``)."""
    return {"key": key}


def _key(f: dataclasses.Field) -> str:
    return f.metadata.get("key", f.name)


def _choice(value: Any, allowed: tuple, where: str, error: type[ImuedgeError]) -> Any:
    """A field with a fixed set of values (``typing.Literal``). YAML 1.1 reads unquoted on/off as
    booleans, so True/False are taken as "on"/"off" where those are the allowed values."""
    if isinstance(value, bool) and {"on", "off"} <= set(allowed):
        value = "on" if value else "off"
    if isinstance(value, bool) or value not in allowed:
        raise error(f"{where}: {value!r} is not one of the allowed values {list(allowed)}")
    return value


def _enum(value: Any, hint: type[Enum], where: str, error: type[ImuedgeError]) -> Enum:
    try:
        return hint(value)
    except ValueError:
        raise error(f"{where}: {value!r} is not one of the allowed values {[e.value for e in hint]}") from None


def _union(value: Any, args: tuple, where: str, error: type[ImuedgeError]) -> Any:
    """The first member of the union that takes the value; the first member's complaint if none does."""
    if value is None and type(None) in args:
        return None
    first = None
    for arg in (a for a in args if a is not type(None)):
        try:
            return _coerce(value, arg, where, error)
        except error as exc:
            first = first or exc
    raise first


def _coerce(value: Any, hint: Any, where: str, error: type[ImuedgeError] = ConfigError) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Any:
        return value
    if origin is typing.Literal:
        return _choice(value, args, where, error)
    if isinstance(hint, type) and issubclass(hint, Enum):
        return _enum(value, hint, where, error)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise error(f"{where}: expected a mapping for {hint.__name__}, got {type(value).__name__}")
        return from_dict(hint, value, where, error)
    if origin is typing.Union or origin is types.UnionType:
        return _union(value, args, where, error)
    if origin is dict:
        if not isinstance(value, dict):
            raise error(f"{where}: expected a mapping, got {type(value).__name__}")
        item = args[1] if args else Any
        return {k: _coerce(v, item, f"{where}.{k}", error) for k, v in value.items()}
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise error(f"{where}: expected a list, got {type(value).__name__}")
        item = args[0] if args else Any
        items = [_coerce(v, item, f"{where}[{i}]", error) for i, v in enumerate(value)]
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
        raise error(f"{where}: expected {hint.__name__}, got {value!r}")
    return value


def from_dict(cls: type[T], data: dict[str, Any], where: str = "config", error: type[ImuedgeError] = ConfigError) -> T:
    """Build dataclass ``cls`` from ``data``; ``error`` (ConfigError by default) names the key path of any defect."""
    if not isinstance(data, dict):
        raise error(f"{where}: expected a mapping for {cls.__name__}, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {_key(f): f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise error(f"{where}: unknown key(s) {unknown}; allowed: {sorted(fields)}")
    kwargs = {}
    for key, field in fields.items():
        if key in data:
            kwargs[field.name] = _coerce(data[key], hints[field.name], f"{where}.{key}", error)
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise error(f"{where}: required key {key!r} is missing")
    try:
        return cls(**kwargs)
    except error as exc:  # a dataclass's own checks (__post_init__) name the key; add where it sits
        raise error(f"{where}.{exc}") from None


def to_plain_data(value: Any) -> Any:
    """A (nested) dataclass as JSON-ready data, in field order: Enums by value, tuples as lists, and the fields
    marked ``OMIT_IF_NONE`` left out while None."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {_key(f): to_plain_data(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not (f.metadata.get("omit_if_none") and getattr(value, f.name) is None)}
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, (list, tuple)):
        return [to_plain_data(v) for v in value]
    if isinstance(value, dict):
        return {k: to_plain_data(v) for k, v in value.items()}
    return value


def safe_load_yaml(text: str, where: str) -> Any:
    """``yaml.safe_load`` that refuses a key given twice in one mapping, naming both lines: PyYAML keeps the last
    silently (a second ``source:`` would drop the first one's settings)."""
    import yaml

    class _UniqueKeyLoader(yaml.SafeLoader):
        def construct_mapping(self, node, deep=False):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                if not isinstance(key, (str, int, float, bool)) and key is not None:  # `? [a, b]`: no config key
                    raise ConfigError(f"{where}: line {line}: a key must be a name, got {type(key).__name__} {key!r}")
                if key in seen:
                    raise ConfigError(f"{where}: key {key!r} given twice (lines {seen[key]} and {line}); keep one")
                seen[key] = line
            return super().construct_mapping(node, deep)

    try:
        return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 — a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML: {exc}") from None


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """The top-level mapping of a YAML file (ConfigError if missing, not UTF-8, invalid, a key given twice, or
    not a mapping)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    data = safe_load_yaml(text, str(path)) or {}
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
        try:
            node[leaf] = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ConfigError(f"override {item!r}: the value is not valid YAML ({exc.problem or exc})") from None
    return data


def load_config(path: str | Path, cls: type[T], overrides: list[str] | None = None) -> T:
    """Read a YAML file onto dataclass ``cls``, after optional ``section.key=value`` overrides."""
    data = apply_overrides(read_yaml_mapping(path), overrides or [])
    return from_dict(cls, data, where=str(path))


def config_to_dict(cfg: Any) -> Any:
    """The resolved config as plain data (JSON/YAML-ready), each field under its key in the file."""
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        return {_key(f): config_to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, (list, tuple)):
        return type(cfg)(config_to_dict(v) for v in cfg)
    if isinstance(cfg, dict):
        return {k: config_to_dict(v) for k, v in cfg.items()}
    return cfg
