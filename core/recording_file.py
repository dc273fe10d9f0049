"""The project's own recording file: ``*.imurec.npz`` — documented in docs/recording_format.md.

A numpy ``.npz`` archive (zip of ``.npy`` arrays; readable from any language with a zip and npy
reader, no pickle) plus one JSON entry, ``header``, that makes the file self-describing: format
name, schema version, recording metadata, and for every array its unit and description. numpy
is the only dependency, so the runtime's logger (vehicle install) and the simulator write it.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from imuedge.core.atomic_files import replacing_file
from imuedge.core.errors import DataError
from imuedge.core.recording import ARRAY_FIELDS, FIELD_UNITS, OPTIONAL_FIELDS, Recording

FORMAT_NAME = "imuedge-recording"
SCHEMA_VERSION = 1
SUFFIX = ".imurec.npz"
_HEADER_KEY = "header"
_EXTRA_PREFIX = "extra__"
_FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_REQUIRED_ARRAYS = tuple(f for f in ARRAY_FIELDS if f not in OPTIONAL_FIELDS)


def write_recording(recording: Recording, path: str | Path) -> Path:
    """Write ``recording`` (validated first) to ``path``; returns the path written. The file is whole or absent:
    written to a temporary name beside it, fsynced and renamed over it (a full disk or a kill mid-write leaves the
    previous file, or none); a path that cannot be written is one DataError naming it.

    The unit of each extra array is taken from ``recording.meta["extra_units"][name]``.
    """
    recording.validate()
    path = Path(path)
    if not path.name.endswith(SUFFIX):
        path = path.with_name(path.name + SUFFIX)
    arrays: dict[str, np.ndarray] = {}
    fields: dict[str, Any] = {}
    for name in ARRAY_FIELDS:
        value = getattr(recording, name)
        if value is None:
            continue
        arrays[name] = np.asarray(value)
        unit, description = FIELD_UNITS[name]
        fields[name] = {"unit": unit, "description": description, "shape": list(arrays[name].shape)}
    extra_units = recording.meta.get("extra_units", {})
    for name, value in recording.extras.items():
        arrays[_EXTRA_PREFIX + name] = np.asarray(value)
        fields[_EXTRA_PREFIX + name] = {
            "unit": extra_units.get(name, ""),
            "description": "extra array",
            "shape": list(np.shape(value)),
        }
    return _write_file(path, _header(recording.name, recording.source, recording.rate_hz, recording.world_frame,
                                     recording.meta, fields), arrays.items())


def _header(name: str, source: str, rate_hz: float, world_frame: str, meta: dict, fields: dict) -> dict[str, Any]:
    return {
        "format": FORMAT_NAME,
        "schema_version": SCHEMA_VERSION,
        "name": name,
        "source": source,
        "rate_hz": float(rate_hz),
        "world_frame": world_frame,
        "quaternion_convention": "w, x, y, z; body to world",
        "meta": meta,
        "fields": fields,
    }


def _write_file(path: Path, header: dict[str, Any], arrays) -> Path:
    """``arrays``: (name, array or a function that makes it) in file order; the header goes last."""
    items = [*arrays, (_HEADER_KEY, np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8))]
    try:
        with replacing_file(path, "wb") as file:
            _write_npz_deterministic(file, items)
    except OSError as exc:
        raise DataError(f"{path}: cannot write the recording ({exc.strerror or exc}); nothing was left under that name "
                        "(an earlier file there is unchanged)") from None
    return path


def write_recording_arrays(path: str | Path, name: str, source: str, rate_hz: float, meta: dict,
                           arrays: list[tuple[str, tuple[int, ...], str, str, Any]], world_frame: str = "ENU") -> Path:
    """A recording written one array at a time — (name, shape, unit, description, a function that makes it or its
    ``ArrayBlocks``), the standard fields by name, extras with their ``extra__`` name — each made just before it is
    written and dropped after, so memory is one array (or one block), not the recording: how a long run's journal
    becomes its file. The caller guarantees what ``Recording.validate`` would check (the runtime's journal reader
    does); the bytes are those ``write_recording`` writes for the same arrays."""
    path = Path(path)
    if not path.name.endswith(SUFFIX):
        path = path.with_name(path.name + SUFFIX)
    fields = {key: {"unit": unit, "description": description, "shape": list(shape)}
              for key, shape, unit, description, _ in arrays}
    return _write_file(path, _header(name, source, rate_hz, world_frame, meta, fields),
                       ((key, make) for key, _, _, _, make in arrays))


class ArrayBlocks(NamedTuple):
    """An array written block by block (rows in order), never whole in memory: what a long run's column becomes."""

    dtype: np.dtype
    shape: tuple[int, ...]
    blocks: Iterable[np.ndarray]


def _write_npz_deterministic(file, arrays) -> None:
    """Like ``np.savez_compressed`` but with fixed zip timestamps, so equal data gives equal bytes. ``arrays``:
    (name, array, ``ArrayBlocks`` or a function that makes either) pairs, written in that order."""
    with zipfile.ZipFile(file, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in arrays:
            if callable(value):
                value = value()
            info = zipfile.ZipInfo(name + ".npy", date_time=_FIXED_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(info, "w", force_zip64=True) as fh:
                if isinstance(value, ArrayBlocks):
                    _write_blocks(fh, value)
                else:
                    np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)


def _write_blocks(fh, value: ArrayBlocks) -> None:
    """The bytes ``np.lib.format.write_array`` writes for the whole array (a version 1.0 header, then the data in C
    order), from its blocks; DataError where the blocks do not add up to the shape."""
    np.lib.format.write_array_header_1_0(fh, {"descr": np.lib.format.dtype_to_descr(np.dtype(value.dtype)),
                                              "fortran_order": False, "shape": tuple(value.shape)})
    rows = 0
    for block in value.blocks:
        block = np.ascontiguousarray(block, dtype=value.dtype)
        if block.shape[1:] != tuple(value.shape[1:]):
            raise DataError(f"a block of shape {block.shape} in an array of shape {value.shape}")
        fh.write(block.tobytes())
        rows += len(block)
    if rows != value.shape[0]:
        raise DataError(f"blocks of {rows} rows for an array of {value.shape[0]}")


def read_header(path: str | Path) -> dict[str, Any]:
    """The JSON header of a recording file, checked for format name and schema version."""
    with _open_archive(path) as archive:
        return _parse_header(archive, path)


def read_recording(path: str | Path) -> Recording:
    """Load and validate a recording file; DataError names the file and the field on any defect."""
    path = Path(path)
    with _open_archive(path) as archive:
        header = _parse_header(archive, path)
        listed = set(header.get("fields", {}))
        present = set(archive.files) - {_HEADER_KEY}
        for name in _REQUIRED_ARRAYS:
            if name not in present:
                raise DataError(f"{path}: required field {name!r} is missing")
        if listed != present:
            raise DataError(f"{path}: header lists fields {sorted(listed)} but the archive holds {sorted(present)}")
        values = {name: _member(archive, name, path) for name in present}
    extras = {k[len(_EXTRA_PREFIX):]: v for k, v in values.items() if k.startswith(_EXTRA_PREFIX)}
    try:
        recording = Recording(
            name=str(header["name"]),
            source=str(header["source"]),
            rate_hz=_header_number(header, "rate_hz", path),
            world_frame=str(header.get("world_frame", "ENU")),
            meta=dict(header.get("meta", {})),
            extras=extras,
            **{name: values.get(name) for name in ARRAY_FIELDS},
        )
    except KeyError as exc:
        raise DataError(f"{path}: header key {exc.args[0]!r} is missing") from None
    return recording.validate(origin=str(path))


def _open_archive(path: str | Path):
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such recording file")
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DataError(f"{path}: not an imuedge recording (.npz archive): {exc or type(exc).__name__}") from None


def _member(archive, name: str, path) -> np.ndarray:
    """One array of the archive; a damaged member (bad CRC, cut short, pickled) is an error naming it."""
    try:
        return archive[name]
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise DataError(f"{path}: field {name!r} cannot be read ({exc or type(exc).__name__}): the file is damaged") from None


def _header_number(header: dict, key: str, path) -> float:
    value = header[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DataError(f"{path}: header key {key!r} is {value!r}, expected a number")
    return float(value)


def _parse_header(archive, path) -> dict[str, Any]:
    if _HEADER_KEY not in archive.files:
        raise DataError(f"{path}: field {_HEADER_KEY!r} is missing: not an imuedge recording")
    try:
        header = json.loads(archive[_HEADER_KEY].tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: header is not valid JSON: {exc}") from None
    if not isinstance(header, dict):
        raise DataError(f"{path}: header is JSON but not an object ({type(header).__name__})")
    if header.get("format") != FORMAT_NAME:
        raise DataError(f"{path}: header format is {header.get('format')!r}, expected {FORMAT_NAME!r}")
    version = header.get("schema_version")
    if version != SCHEMA_VERSION:
        raise DataError(f"{path}: schema_version {version!r} is not supported (this imuedge reads {SCHEMA_VERSION})")
    return header
