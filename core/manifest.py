"""``manifest.json`` of a model directory, typed: the only contract between export/ and runtime/.

Parsed and validated once, where the model directory is opened (``Manifest.from_dict``); the writers
(``imuedge export``, ``imuedge quantize``) build a ``Manifest`` and add file entries through it; every
reader uses its fields. A wrong type, an unknown key, a missing step or an inconsistent entry is a
``ModelError`` naming the manifest and the field. The JSON layout is schema version 1, unchanged:
``to_dict`` writes exactly what the shipped manifests hold.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.atomic_files import write_text_atomic
from imuedge.core.errors import ModelError
from imuedge.core.window_increments import ABSOLUTE_OUTPUTS, RESIDUAL_OUTPUTS

SCHEMA_VERSION = 1
MANIFEST_FILE = "manifest.json"
MANIFEST_HASH_FILE = "manifest.sha256"  # ``sha256sum`` format: `sha256sum -c manifest.sha256` checks it too
IMU_INPUT = "imu"  # the one model input: [1, T, 6] = gyro rad/s (3), specific force m/s² (3), body frame
IMU_CHANNELS = 6
IMU_INPUT_UNITS = "gyr rad/s (3), acc m/s^2 (3), body frame"
STATE_IO = "each state tensor X is fed as X_in and returned as X_out"
FRAMES_AXIS = "T"  # the symbolic frame axis in shapes


class ModelKind(str, Enum):
    UGDN = "ugdn"
    GYROS_NET = "gyros_net"
    GYRO_CALIBRATION = "gyro_calibration"  # Ĉω·ω alone: a learned scale/misalignment matrix, no network
    DPI_LSTM = "dpi_lstm"

    @property
    def corrects_gyro(self) -> bool:
        """Gyro denoisers output a corrected rate; DPI-LSTM outputs pose increments."""
        return self in GYRO_KINDS


GYRO_KINDS = frozenset({ModelKind.UGDN, ModelKind.GYROS_NET, ModelKind.GYRO_CALIBRATION})
GYRO_DENOISER_KINDS = frozenset({ModelKind.UGDN, ModelKind.GYROS_NET})  # the ones with a network correction ω̃


class ModelForm(str, Enum):
    STREAMING = "streaming"  # gyro denoisers: conv shift buffers + LSTM h/c
    STATEFUL = "stateful"  # DPI-LSTM carrying h/c from frame to frame
    WINDOW = "window"  # DPI-LSTM recomputing a window from a raw-frame buffer


class IncrementForm(str, Enum):
    """What a DPI-LSTM graph outputs: the window increments, or corrections to the runtime's own
    preintegration of the window (residual DPI-LSTM, ``core.window_increments``)."""

    ABSOLUTE = "absolute"
    RESIDUAL = "residual"


class Precision(str, Enum):
    FLOAT = "float"
    INT8 = "int8"


class FileRole(str, Enum):
    STREAMING_STEP = "streaming_step"
    STREAMING_STEP_INT8 = "streaming_step_int8"
    SEQUENCE = "sequence"
    GOLDEN = "golden_vectors"  # frames and PyTorch outputs for them (imuedge verify)

    @staticmethod
    def step_for(precision: Precision | str) -> FileRole:
        return {Precision.FLOAT: FileRole.STREAMING_STEP, Precision.INT8: FileRole.STREAMING_STEP_INT8}[Precision(precision)]


def state_input_name(state_name: str) -> str:
    return f"{state_name}_in"


def state_output_name(state_name: str) -> str:
    return f"{state_name}_out"


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# --- the parts --------------------------------------------------------------------------------
@dataclass(frozen=True)
class TensorSpec:
    shape: tuple  # ints and the symbolic frame axis "T"
    dtype: str = "float32"
    units: str | None = None

    @property
    def width(self) -> int:
        return int(self.shape[-1])

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"shape": list(self.shape), "dtype": self.dtype}
        if self.units is not None:
            out["units"] = self.units
        return out


@dataclass(frozen=True)
class StateSpec:
    name: str
    shape: tuple[int, ...]
    dtype: str = "float32"
    initial_value: float = 0.0

    @property
    def input_name(self) -> str:
        return state_input_name(self.name)

    @property
    def output_name(self) -> str:
        return state_output_name(self.name)

    def initial_array(self) -> np.ndarray:
        return np.full(self.shape, self.initial_value, dtype=self.dtype)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "shape": list(self.shape), "dtype": self.dtype, "initial_value": self.initial_value}


@dataclass(frozen=True)
class InputConventions:
    rest_calibration: bool  # the model was trained on rest-calibrated gyro (bias of the start-up rest removed)
    rest_window_s: float  # length of that start-up rest window

    def to_dict(self) -> dict[str, Any]:
        return {"rest_calibration": self.rest_calibration, "rest_window_s": self.rest_window_s}


@dataclass(frozen=True)
class SourceCheckpoint:
    path: str
    path_from_this_directory: str
    git_commit: str | None
    command: str | None
    metrics: dict[str, float]
    parameters: int | None
    split: dict[str, list[str]]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class DeployGate:
    """``imuedge export``'s verdict: the model's recorded test metric against the no-model baseline, same recordings
    (lower is better); ``exported_anyway``: it failed (or could not be judged) and ``--allow-worse`` was given."""

    metric: str
    model_value: float | None
    baseline: str
    baseline_value: float | None
    passes: bool
    exported_anyway: bool

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ShippedPipeline:
    """What the directory is one stage of, and what chose it: ``name`` is the evaluation row it ships (e.g.
    ``model+vqf``, ``model_ccal_only+vqf``, ``rest_calibrated+vqf``), ``attitude_filter`` the stage the runtime
    should feed its rates to (``estimator.attitude.filter``), ``chosen_by`` the cross-validated figures behind the
    choice (metric, value, std, runs, the cv.json, every candidate's mean) — None where no cross-validation chose it."""

    name: str
    attitude_filter: str
    chosen_by: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class FileEntry:
    """One file of the directory; ``sha256`` is None until the manifest is written."""

    role: FileRole
    chunk_frames: int | None = None  # streaming steps: frames per call
    note: str | None = None
    quantized_from: str | None = None  # int8 steps: the float file
    static_qdq_ops: tuple[str, ...] | None = None
    dynamic_ops: tuple[str, ...] | None = None
    size_ratio_vs_float: float | None = None
    parity_vs_float: dict[str, Any] | None = None
    golden: dict[str, Any] | None = None  # golden vectors: frames, spans, tolerances (float_max_abs, int8_max_abs)
    sha256: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # field order is the JSON order; sha256 last
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = value.value if isinstance(value, Enum) else list(value) if isinstance(value, tuple) else value
        return out


# --- the manifest ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Manifest:
    model_kind: ModelKind
    form: ModelForm
    sample_rate_hz: float
    outputs: dict[str, TensorSpec]
    state: tuple[StateSpec, ...]
    warmup_frames: int  # the first outputs of a window model are not yet valid
    chunk_sizes: tuple[int, ...]
    receptive_field_frames: int | None  # None: unbounded (an LSTM carrying state)
    input_conventions: InputConventions
    source_checkpoint: SourceCheckpoint
    exported_with: dict[str, Any]
    files: dict[str, FileEntry]
    increment_window_frames: int | None = None  # DPI-LSTM: frames each pose increment spans
    increment_form: IncrementForm | None = None  # DPI-LSTM: absent in manifests written before residual models = absolute
    deploy_gate: DeployGate | None = None  # written by export since the gate exists
    pipeline: ShippedPipeline | None = None  # gyro models exported with a cross-validation behind them
    inputs: dict[str, TensorSpec] = field(default_factory=lambda: {
        IMU_INPUT: TensorSpec((1, FRAMES_AXIS, IMU_CHANNELS), "float32", IMU_INPUT_UNITS)})
    state_io: str = STATE_IO
    schema_version: int = SCHEMA_VERSION

    # --- derived views ---------------------------------------------------------------------
    @property
    def is_dpi(self) -> bool:
        return self.model_kind is ModelKind.DPI_LSTM

    @property
    def is_residual(self) -> bool:
        return self.increment_form is IncrementForm.RESIDUAL

    @property
    def output_names(self) -> list[str]:
        return list(self.outputs)

    def initial_state(self) -> dict[str, np.ndarray]:
        """Fresh state tensors keyed by their graph input names (``X_in``)."""
        return {s.input_name: s.initial_array() for s in self.state}

    def step_file_name(self, precision: Precision | str = Precision.FLOAT, chunk_frames: int = 1) -> str | None:
        role = FileRole.step_for(precision)
        for name, entry in self.files.items():
            if entry.role is role and entry.chunk_frames == chunk_frames:
                return name
        return None

    def step_chunks(self, precision: Precision | str = Precision.FLOAT) -> list[int]:
        role = FileRole.step_for(precision)
        return sorted(e.chunk_frames for e in self.files.values() if e.role is role)

    def with_files(self, added: dict[str, FileEntry]) -> Manifest:
        """A copy with ``added`` entries (new or replacing); every sha256 is recomputed when written."""
        files = {name: dataclasses.replace(e, sha256=None) for name, e in {**self.files, **added}.items()}
        return dataclasses.replace(self, files=files)

    # --- JSON -------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "schema_version": self.schema_version, "model_kind": self.model_kind.value, "form": self.form.value,
            "sample_rate_hz": self.sample_rate_hz,
            "inputs": {n: s.to_dict() for n, s in self.inputs.items()},
            "outputs": {n: s.to_dict() for n, s in self.outputs.items()},
            "state": [s.to_dict() for s in self.state], "state_io": self.state_io, "warmup_frames": self.warmup_frames}
        if self.increment_window_frames is not None:
            out["increment_window_frames"] = self.increment_window_frames
        if self.increment_form is not None:
            out["increment_form"] = self.increment_form.value
        out.update({"chunk_sizes": list(self.chunk_sizes), "receptive_field_frames": self.receptive_field_frames,
                    "input_conventions": self.input_conventions.to_dict(),
                    "source_checkpoint": self.source_checkpoint.to_dict(), "exported_with": dict(self.exported_with)})
        if self.deploy_gate is not None:
            out["deploy_gate"] = self.deploy_gate.to_dict()
        if self.pipeline is not None:
            out["pipeline"] = self.pipeline.to_dict()
        out["files"] = {n: e.to_dict() for n, e in self.files.items()}
        return out

    @staticmethod
    def from_dict(data: Any, where: str = MANIFEST_FILE) -> Manifest:
        return _parse_manifest(_Fields(data, where))

    def write(self, directory: str | Path) -> Path:
        """``manifest.json`` with the sha256 of every file it lists, computed now."""
        directory = Path(directory)
        files = {}
        for name, entry in self.files.items():
            if not (directory / name).is_file():
                raise ModelError(f"{directory / name}: listed in the manifest being written but missing")
            files[name] = dataclasses.replace(entry, sha256=sha256_file(directory / name))
        hashed = dataclasses.replace(self, files=files)
        _check_consistency(hashed, str(directory / MANIFEST_FILE))
        path = directory / MANIFEST_FILE
        write_text_atomic(path, json.dumps(hashed.to_dict(), indent=1, allow_nan=False) + "\n")
        write_manifest_hash(directory)
        return path


def read_manifest(path: str | Path) -> Manifest:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise ModelError(f"{path}: cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: not valid JSON ({exc})") from None
    return Manifest.from_dict(data, str(path))


# --- parsing ------------------------------------------------------------------------------------
class _Fields:
    """Typed reads from one JSON object; every defect is a ModelError naming the file and key path."""

    def __init__(self, data: Any, where: str, path: str = ""):
        if not isinstance(data, dict):
            raise ModelError(f"{where}: {path or 'top level'} must be an object, got {type(data).__name__}")
        self.data, self.where, self.path = data, where, path
        self._read: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, expected: str) -> ModelError:
        value = self.data.get(key, "<missing>")
        return ModelError(f"{self.where}: {self._name(key)} = {value!r}, expected {expected}")

    def raw(self, key: str, default: Any = dataclasses.MISSING) -> Any:
        self._read.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                raise ModelError(f"{self.where}: required key {self._name(key)!r} is missing")
            return default
        return self.data[key]

    def integer(self, key: str, minimum: int = 0, optional: bool = False, default: Any = dataclasses.MISSING) -> int | None:
        value = self.raw(key, None if optional and default is dataclasses.MISSING else default)
        if value is None and optional:
            return None
        if type(value) is not int or value < minimum:
            raise self.error(key, f"an integer ≥ {minimum}" + (" or null" if optional else ""))
        return value

    def number(self, key: str, positive: bool = False) -> float:
        value = self.raw(key)
        if type(value) not in (int, float) or not np.isfinite(value) or (positive and value <= 0):
            raise self.error(key, "a finite number" + (" > 0" if positive else ""))
        return float(value)

    def boolean(self, key: str) -> bool:
        value = self.raw(key)
        if type(value) is not bool:
            raise self.error(key, "true or false")
        return value

    def text(self, key: str, optional: bool = False) -> str | None:
        value = self.raw(key, None if optional else dataclasses.MISSING)
        if value is None and optional:
            return None
        if not isinstance(value, str):
            raise self.error(key, "a string")
        return value

    def choice(self, key: str, enum: type[Enum]) -> Any:
        value = self.raw(key)
        try:
            return enum(value)
        except ValueError:
            raise self.error(key, f"one of {[e.value for e in enum]}") from None

    def obj(self, key: str, optional: bool = False) -> _Fields | None:
        value = self.raw(key, None if optional else dataclasses.MISSING)
        if value is None and optional:
            return None
        return _Fields(value, self.where, self._name(key))

    def mapping(self, key: str) -> dict[str, Any]:
        value = self.raw(key)
        if not isinstance(value, dict):
            raise self.error(key, "an object")
        return value

    def items(self, key: str) -> list:
        value = self.raw(key)
        if not isinstance(value, list):
            raise self.error(key, "a list")
        return value

    def done(self) -> None:
        unknown = sorted(set(self.data) - self._read)
        if unknown:
            raise ModelError(f"{self.where}: unknown key(s) {[self._name(k) for k in unknown]} "
                             "(a manifest from a newer imuedge, or edited by hand)")


def _shape(value: Any, where: str, name: str, symbolic: bool) -> tuple:
    """Tensor shapes: integers ≥ 0 (a conv with kernel 1 buffers 0 frames), or "T" for the frame axis of I/O."""
    ok = isinstance(value, list) and value and all(
        (type(d) is int and d >= 0) or (symbolic and d == FRAMES_AXIS) for d in value)
    if not ok:
        raise ModelError(f"{where}: {name}.shape = {value!r}, expected a list of integers ≥ 0"
                         + (f" (or {FRAMES_AXIS!r} for the frame axis)" if symbolic else ""))
    return tuple(value)


def _tensor_specs(f: _Fields, key: str) -> dict[str, TensorSpec]:
    specs = {}
    for name, value in f.mapping(key).items():
        t = _Fields(value, f.where, f"{key}.{name}")
        spec = TensorSpec(_shape(t.raw("shape"), f.where, f"{key}.{name}", symbolic=True), t.text("dtype"),
                          t.text("units", optional=True))
        t.done()
        if spec.dtype != "float32" or type(spec.shape[-1]) is not int:
            raise ModelError(f"{f.where}: {key}.{name} must be float32 with a fixed last axis, got {spec}")
        specs[name] = spec
    return specs


def _state_specs(f: _Fields) -> tuple[StateSpec, ...]:
    specs = []
    for i, value in enumerate(f.items("state")):
        s = _Fields(value, f.where, f"state[{i}]")
        specs.append(StateSpec(s.text("name"), _shape(s.raw("shape"), f.where, f"state[{i}]", symbolic=False),
                               s.text("dtype"), s.number("initial_value")))
        s.done()
    return tuple(specs)


def _file_entry(name: str, value: Any, where: str) -> FileEntry:
    e = _Fields(value, where, f"files.{name}")
    ops = {}
    for key in ("static_qdq_ops", "dynamic_ops"):
        raw = e.raw(key, None)
        if raw is not None and not (isinstance(raw, list) and all(isinstance(x, str) for x in raw)):
            raise e.error(key, "a list of operator names")
        ops[key] = None if raw is None else tuple(raw)
    ratio = e.raw("size_ratio_vs_float", None)
    if ratio is not None and type(ratio) not in (int, float):
        raise e.error("size_ratio_vs_float", "a number")
    parity = e.raw("parity_vs_float", None)
    if parity is not None and not isinstance(parity, dict):
        raise e.error("parity_vs_float", "an object")
    golden = _golden_record(e)
    entry = FileEntry(role=e.choice("role", FileRole), chunk_frames=e.integer("chunk_frames", 1, optional=True),
                      note=e.text("note", optional=True), quantized_from=e.text("quantized_from", optional=True),
                      size_ratio_vs_float=ratio, parity_vs_float=parity, golden=golden,
                      sha256=e.text("sha256", optional=True), **ops)
    e.done()
    return entry


def _golden_record(e: _Fields) -> dict[str, Any] | None:
    """The golden entry's record; its tolerances are what verify trusts, so their types are checked here."""
    golden = e.raw("golden", None)
    if golden is None:
        return None
    if not isinstance(golden, dict):
        raise e.error("golden", "an object")
    if type(golden.get("float_max_abs")) not in (int, float) or not golden["float_max_abs"] > 0:
        raise e.error("golden.float_max_abs", "a positive number")
    int8 = golden.get("int8_max_abs", {})
    if not isinstance(int8, dict) or not all(
            isinstance(per, dict) and all(type(t) in (int, float) and t > 0 for t in per.values()) for per in int8.values()):
        raise e.error("golden.int8_max_abs", "an object {int8 file: {output: positive number}}")
    return golden


def _source_checkpoint(f: _Fields) -> SourceCheckpoint:
    s = f.obj("source_checkpoint")
    split = s.raw("split", {})
    if not isinstance(split, dict):
        raise s.error("split", "an object {split name: [recording names]}")
    source = SourceCheckpoint(path=s.text("path"), path_from_this_directory=s.text("path_from_this_directory"),
                              git_commit=s.text("git_commit", optional=True), command=s.text("command", optional=True),
                              metrics=s.raw("metrics", {}), parameters=s.integer("parameters", 0, optional=True),
                              split={k: list(v) for k, v in split.items()})
    s.done()
    return source


def _deploy_gate(f: _Fields) -> DeployGate | None:
    g = f.obj("deploy_gate", optional=True)
    if g is None:
        return None
    values = {}
    for key in ("model_value", "baseline_value"):
        v = g.raw(key, None)
        if v is not None and type(v) not in (int, float):
            raise g.error(key, "a number or null")
        values[key] = v
    gate = DeployGate(g.text("metric"), values["model_value"], g.text("baseline"), values["baseline_value"],
                      g.boolean("passes"), g.boolean("exported_anyway"))
    g.done()
    return gate


def _pipeline(f: _Fields) -> ShippedPipeline | None:
    p = f.obj("pipeline", optional=True)
    if p is None:
        return None
    chosen_by = p.raw("chosen_by", None)
    if chosen_by is not None and not isinstance(chosen_by, dict):
        raise p.error("chosen_by", "an object or null")
    pipeline = ShippedPipeline(p.text("name"), p.text("attitude_filter"), chosen_by)
    p.done()
    return pipeline


def _parse_manifest(f: _Fields) -> Manifest:
    version = f.raw("schema_version", None)
    if version != SCHEMA_VERSION:
        raise ModelError(f"{f.where}: schema_version {version!r}, this imuedge reads {SCHEMA_VERSION}")
    conventions = f.obj("input_conventions")
    manifest = Manifest(
        schema_version=version, model_kind=f.choice("model_kind", ModelKind), form=f.choice("form", ModelForm),
        sample_rate_hz=f.number("sample_rate_hz", positive=True),
        inputs=_tensor_specs(f, "inputs"), outputs=_tensor_specs(f, "outputs"), state=_state_specs(f),
        state_io=f.text("state_io"), warmup_frames=f.integer("warmup_frames", 0),
        increment_window_frames=f.integer("increment_window_frames", 1, optional=True),
        increment_form=f.choice("increment_form", IncrementForm) if f.raw("increment_form", None) is not None else None,
        chunk_sizes=tuple(f.items("chunk_sizes")),
        receptive_field_frames=f.integer("receptive_field_frames", 1, optional=True),
        input_conventions=InputConventions(conventions.boolean("rest_calibration"),
                                           conventions.number("rest_window_s", positive=True)),
        source_checkpoint=_source_checkpoint(f), exported_with=f.mapping("exported_with"), deploy_gate=_deploy_gate(f),
        pipeline=_pipeline(f), files={name: _file_entry(name, value, f.where) for name, value in f.mapping("files").items()})
    conventions.done()
    f.done()
    _check_consistency(manifest, f.where)
    return manifest


def _check_consistency(m: Manifest, where: str) -> None:
    """What the runtime relies on, checked once: the input, outputs, steps for every chunk, DPI's span."""
    imu = m.inputs.get(IMU_INPUT)
    if set(m.inputs) != {IMU_INPUT} or imu is None or imu.width != IMU_CHANNELS:
        raise ModelError(f"{where}: inputs must be exactly {{{IMU_INPUT!r}: [1, T, {IMU_CHANNELS}]}}, got {list(m.inputs)}")
    if not m.outputs:
        raise ModelError(f"{where}: outputs is empty")
    if m.model_kind.corrects_gyro and (list(m.outputs) != ["gyr_corrected_rad_s"] or m.outputs["gyr_corrected_rad_s"].width != 3):
        raise ModelError(f"{where}: a {m.model_kind.value} model has one output gyr_corrected_rad_s [1, T, 3], got {list(m.outputs)}")
    if m.is_dpi and m.increment_window_frames is None:
        raise ModelError(f"{where}: a DPI-LSTM manifest needs increment_window_frames (re-export it with `imuedge export`: "
                         "the runtime composes increments over exactly that many frames)")
    if m.increment_form is not None and not m.is_dpi:
        raise ModelError(f"{where}: increment_form is for DPI-LSTM models only")
    if m.is_dpi:
        expected = RESIDUAL_OUTPUTS if m.is_residual else ABSOLUTE_OUTPUTS
        if {n: o.width for n, o in m.outputs.items()} != expected:
            form = (m.increment_form or IncrementForm.ABSOLUTE).value
            raise ModelError(f"{where}: {'an' if form == 'absolute' else 'a'} {form} DPI-LSTM model has outputs "
                             f"{expected} ([1, T, width]), got {list(m.outputs)}")
    if not all(type(c) is int and c > 0 for c in m.chunk_sizes) or 1 not in m.chunk_sizes:
        raise ModelError(f"{where}: chunk_sizes = {list(m.chunk_sizes)}, expected positive integers including 1")
    for chunk in m.chunk_sizes:
        if m.step_file_name(Precision.FLOAT, chunk) is None:
            raise ModelError(f"{where}: chunk size {chunk} listed but no streaming_step file has chunk_frames {chunk}")
    for name, entry in m.files.items():
        is_step = entry.role in (FileRole.STREAMING_STEP, FileRole.STREAMING_STEP_INT8)
        if is_step != (entry.chunk_frames is not None):
            raise ModelError(f"{where}: files.{name}: chunk_frames is required on streaming steps and only there")
        if entry.role is FileRole.STREAMING_STEP_INT8 and entry.quantized_from not in m.files:
            raise ModelError(f"{where}: files.{name}: quantized_from {entry.quantized_from!r} is not a file of this manifest")
        if (entry.role is FileRole.GOLDEN) != (entry.golden is not None):
            raise ModelError(f"{where}: files.{name}: the golden record is required on golden_vectors files and only there")
    if sum(e.role is FileRole.GOLDEN for e in m.files.values()) > 1:
        raise ModelError(f"{where}: more than one golden_vectors file")


def write_manifest_hash(directory: str | Path) -> Path:
    """``manifest.sha256`` for the manifest as it is now (the manifest covered by a hash, as its files are)."""
    directory = Path(directory)
    return write_text_atomic(directory / MANIFEST_HASH_FILE, f"{sha256_file(directory / MANIFEST_FILE)}  {MANIFEST_FILE}\n")


def check_manifest_hash(directory: str | Path) -> None:
    """ModelError unless ``manifest.sha256`` matches ``manifest.json`` (a hand edit is refused, not half-trusted)."""
    directory = Path(directory)
    hash_path = directory / MANIFEST_HASH_FILE
    if not hash_path.is_file():
        raise ModelError(f"{directory}: no {MANIFEST_HASH_FILE} (a directory exported before manifests were hashed); "
                         f"re-export it, or accept this manifest as it is with `sha256sum {MANIFEST_FILE} > {MANIFEST_HASH_FILE}`")
    recorded = hash_path.read_text().split()
    actual = sha256_file(directory / MANIFEST_FILE)
    if not recorded or recorded[0] != actual:
        raise ModelError(f"{directory / MANIFEST_FILE}: sha256 {actual[:16]}… does not match {MANIFEST_HASH_FILE} "
                         f"({(recorded or ['nothing'])[0][:16]}…): the manifest was edited after export; re-export, or if "
                         f"the edit is meant, `sha256sum {MANIFEST_FILE} > {MANIFEST_HASH_FILE}`")
