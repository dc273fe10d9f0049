"""``manifest.json`` of a model directory, typed: the only contract between export/ and runtime/.

Parsed and validated once, where the model directory is opened (``Manifest.from_dict``); the writers
(``imuedge export``, ``imuedge quantize``) build a ``Manifest`` and add file entries through it; every
reader uses its fields. The JSON is read through the project's one loader for its own files (``core/config.py``:
types, unknown and missing keys, nested parts); this module keeps what is the manifest's own — the value checks of
each part, the consistency across parts, the hashes. A defect is a ``ModelError`` naming the manifest and the
field. The JSON layout is schema version 1: ``to_dict`` writes exactly what the shipped manifests hold.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Literal

import numpy as np

from imuedge.core.atomic_files import write_text_atomic
from imuedge.core.config import OMIT_IF_NONE, from_dict, to_plain_data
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
    GYRO_NETWORK = "gyro_network"  # a user's class under the model contract (train/models/contract.py)

    @property
    def corrects_gyro(self) -> bool:
        """Gyro denoisers output a corrected rate; DPI-LSTM outputs pose increments."""
        return self in GYRO_KINDS


GYRO_KINDS = frozenset({ModelKind.UGDN, ModelKind.GYROS_NET, ModelKind.GYRO_CALIBRATION, ModelKind.GYRO_NETWORK})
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
def _positive(key: str, value: float | None, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if value is None or not math.isfinite(value) or value <= 0:
        raise ModelError(f"{key}: {value!r}, expected a finite number > 0")


def _at_least(key: str, value: int | None, minimum: int, allow_none: bool = False, maximum: int | None = None) -> None:
    if value is None and allow_none:
        return
    if value is None or isinstance(value, bool) or not isinstance(value, int) or value < minimum \
            or (maximum is not None and value > maximum):
        bound = f"an integer ≥ {minimum}" + (f" and ≤ {maximum:,}" if maximum is not None else "")
        raise ModelError(f"{key}: {value!r}, expected {bound}" + (" or null" if allow_none else ""))


def _at_most(key: str, value: float | None, maximum: float, why: str) -> None:
    """A value that sizes memory the runtime allocates at start: bounded, so a damaged manifest is an error, not an
    allocation of terabytes."""
    if value is not None and value > maximum:
        raise ModelError(f"{key}: {value!r}, expected ≤ {maximum:g} ({why})")


# Bounds on what a manifest sizes: an IMU runs at ≤ 10 kHz, a start-up rest is ≤ 10 min, a window or receptive field
# of ≤ 1,000,000 frames, a state of ≤ 10,000,000 numbers
MAX_SAMPLE_RATE_HZ, MAX_REST_WINDOW_S, MAX_FRAMES, MAX_STATE_NUMBERS = 10_000.0, 600.0, 1_000_000, 10_000_000


@dataclass(frozen=True)
class TensorSpec:
    shape: tuple[int | Literal["T"], ...]  # ints and the symbolic frame axis "T"
    dtype: str = "float32"
    units: str | None = field(default=None, metadata=OMIT_IF_NONE)

    def __post_init__(self):
        if not self.shape or any(d != FRAMES_AXIS and d < 0 for d in self.shape):
            raise ModelError(f"shape: {list(self.shape)!r}, expected integers ≥ 0 (or {FRAMES_AXIS!r} for the frame axis)")
        if self.dtype != "float32" or self.shape[-1] == FRAMES_AXIS:
            raise ModelError(f"dtype, shape: {self.dtype}, {list(self.shape)}: expected float32 with a fixed last axis")

    @property
    def width(self) -> int:
        return int(self.shape[-1])


@dataclass(frozen=True)
class StateSpec:
    name: str
    shape: tuple[int, ...]
    dtype: str = "float32"
    initial_value: float = 0.0

    def __post_init__(self):
        if not self.shape or any(isinstance(d, bool) or not isinstance(d, int) or d < 0 for d in self.shape):
            raise ModelError(f"shape: {list(self.shape)!r}, expected integers ≥ 0")  # a conv with kernel 1 buffers 0 frames
        _at_most("shape's numbers", math.prod(self.shape), MAX_STATE_NUMBERS, "the runtime allocates the state at start")
        if not math.isfinite(self.initial_value):
            raise ModelError(f"initial_value: {self.initial_value!r}, expected a finite number")

    @property
    def input_name(self) -> str:
        return state_input_name(self.name)

    @property
    def output_name(self) -> str:
        return state_output_name(self.name)

    def initial_array(self) -> np.ndarray:
        return np.full(self.shape, self.initial_value, dtype=self.dtype)


@dataclass(frozen=True)
class InputConventions:
    rest_calibration: bool  # the model was trained on rest-calibrated gyro (bias of the start-up rest removed)
    rest_window_s: float  # length of that start-up rest window

    def __post_init__(self):
        _positive("rest_window_s", self.rest_window_s)
        _at_most("rest_window_s", self.rest_window_s, MAX_REST_WINDOW_S, "the runtime buffers the whole window at start")


@dataclass(frozen=True)
class SourceCheckpoint:
    path: str
    path_from_this_directory: str
    git_commit: str | None
    command: str | None
    metrics: dict[str, Any] = field(default_factory=dict)
    parameters: int | None = None
    split: dict[str, list[str]] = field(default_factory=dict)
    # the class the step was converted from ("pkg.module:Class" or "file.py:Class") and the hash of its source
    model_class: str | None = field(default=None, metadata=OMIT_IF_NONE)
    model_class_sha256: str | None = field(default=None, metadata=OMIT_IF_NONE)

    def __post_init__(self):
        _at_least("parameters", self.parameters, 0, allow_none=True)


@dataclass(frozen=True)
class DeployGate:
    """``imuedge export``'s verdict: the shipped pipeline's metric against the best classical pipeline that can ship,
    same recordings (lower is better); ``exported_anyway``: it failed (or could not be judged) and ``--allow-worse``
    was given. ``reason``: the gate's words (why this pipeline ships, or why a learned one did not); ``margin``: the
    paired comparison behind them (improvement, its standard error, folds won)."""

    metric: str
    model_value: float | None
    baseline: str
    baseline_value: float | None
    passes: bool
    exported_anyway: bool
    reason: str | None = field(default=None, metadata=OMIT_IF_NONE)
    margin: dict[str, Any] | None = field(default=None, metadata=OMIT_IF_NONE)


@dataclass(frozen=True)
class ShippedPipeline:
    """What the directory is one stage of, and what chose it: ``name`` is the evaluation row it ships (e.g.
    ``model+vqf``, ``model_ccal_only+vqf``, ``rest_calibrated+vqf``), ``attitude_filter`` the stage the runtime
    should feed its rates to (``estimator.attitude.filter``), ``chosen_by`` the cross-validated figures behind the
    choice (metric, value, std, runs, the cv.json, every candidate's mean) — None where no cross-validation chose it."""

    name: str
    attitude_filter: str
    chosen_by: dict[str, Any] | None = None


@dataclass(frozen=True)
class FileEntry:
    """One file of the directory; ``sha256`` is None until the manifest is written. Field order is the JSON order."""

    role: FileRole
    chunk_frames: int | None = field(default=None, metadata=OMIT_IF_NONE)  # streaming steps: frames per call
    note: str | None = field(default=None, metadata=OMIT_IF_NONE)
    quantized_from: str | None = field(default=None, metadata=OMIT_IF_NONE)  # int8 steps: the float file
    static_qdq_ops: tuple[str, ...] | None = field(default=None, metadata=OMIT_IF_NONE)
    dynamic_ops: tuple[str, ...] | None = field(default=None, metadata=OMIT_IF_NONE)
    size_ratio_vs_float: float | None = field(default=None, metadata=OMIT_IF_NONE)
    parity_vs_float: dict[str, Any] | None = field(default=None, metadata=OMIT_IF_NONE)
    # golden vectors: frames, spans, tolerances (float_max_abs, int8_max_abs)
    golden: dict[str, Any] | None = field(default=None, metadata=OMIT_IF_NONE)
    sha256: str | None = field(default=None, metadata=OMIT_IF_NONE)

    def __post_init__(self):
        _at_least("chunk_frames", self.chunk_frames, 1, allow_none=True, maximum=MAX_FRAMES)
        if self.golden is not None:
            _check_golden_record(self.golden)


def _check_golden_record(golden: dict[str, Any]) -> None:
    """The golden entry's tolerances are what verify trusts: their types are checked."""
    tolerance = golden.get("float_max_abs")
    if type(tolerance) not in (int, float) or not tolerance > 0:
        raise ModelError(f"golden.float_max_abs: {tolerance!r}, expected a positive number")
    int8 = golden.get("int8_max_abs", {})
    if not isinstance(int8, dict) or not all(
            isinstance(per, dict) and all(type(t) in (int, float) and t > 0 for t in per.values()) for per in int8.values()):
        raise ModelError(f"golden.int8_max_abs: {int8!r}, expected an object {{int8 file: {{output: positive number}}}}")


@dataclass(frozen=True)
class PrecisionChoice:
    """The step precision ``imuedge run`` uses when its config says ``precision: auto``, and the measurement it
    was chosen by (at quantization, on ``measured_on``): each candidate int8 node set's T = 1 step time beside the
    float step's, interleaved, and its downstream metric beside float's on the test frames."""

    default: Precision
    reason: str
    measured_on: str
    metric: str
    candidates: tuple[dict[str, Any], ...] = ()


# --- the manifest ------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Manifest:
    """Field order is the JSON order."""

    schema_version: int = SCHEMA_VERSION
    model_kind: ModelKind
    form: ModelForm
    sample_rate_hz: float
    inputs: dict[str, TensorSpec] = field(default_factory=lambda: {
        IMU_INPUT: TensorSpec((1, FRAMES_AXIS, IMU_CHANNELS), "float32", IMU_INPUT_UNITS)})
    outputs: dict[str, TensorSpec]
    state: tuple[StateSpec, ...]
    state_io: str = STATE_IO
    warmup_frames: int  # the first outputs of a window model are not yet valid
    increment_window_frames: int | None = field(default=None, metadata=OMIT_IF_NONE)  # DPI-LSTM: frames per increment
    # DPI-LSTM: absent in manifests written before residual models = absolute
    increment_form: IncrementForm | None = field(default=None, metadata=OMIT_IF_NONE)
    chunk_sizes: tuple[int, ...]
    receptive_field_frames: int | None  # None: unbounded (an LSTM carrying state)
    input_conventions: InputConventions
    source_checkpoint: SourceCheckpoint
    exported_with: dict[str, Any]
    deploy_gate: DeployGate | None = field(default=None, metadata=OMIT_IF_NONE)  # written by export since the gate exists
    pipeline: ShippedPipeline | None = field(default=None, metadata=OMIT_IF_NONE)  # chosen by a cross-validation
    precision_choice: PrecisionChoice | None = field(default=None, metadata=OMIT_IF_NONE)  # written by quantize
    # gyro models, measured at export: the RMS of the change to the gyro, identity or not, and the warnings
    learned: dict[str, Any] | None = field(default=None, metadata=OMIT_IF_NONE)
    files: dict[str, FileEntry]

    def __post_init__(self):
        _positive("sample_rate_hz", self.sample_rate_hz)
        _at_most("sample_rate_hz", self.sample_rate_hz, MAX_SAMPLE_RATE_HZ, "no IMU the runtime reads is faster")
        _at_least("warmup_frames", self.warmup_frames, 0, maximum=MAX_FRAMES)
        _at_least("increment_window_frames", self.increment_window_frames, 1, allow_none=True, maximum=MAX_FRAMES)
        _at_least("receptive_field_frames", self.receptive_field_frames, 1, allow_none=True, maximum=MAX_FRAMES)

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

    def resolve_precision(self, configured: str) -> Precision:
        """``auto``: the precision quantization measured to pay (float where none was measured)."""
        if configured != "auto":
            return Precision(configured)
        return self.precision_choice.default if self.precision_choice is not None else Precision.FLOAT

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
        return to_plain_data(self)

    @staticmethod
    def from_dict(data: Any, where: str = MANIFEST_FILE) -> Manifest:
        """Read through the project's one file loader (``core/config.py``), then the checks that are the manifest's own."""
        version = data.get("schema_version") if isinstance(data, dict) else None
        if version != SCHEMA_VERSION:  # before any field: a newer layout is refused as such, not key by key
            raise ModelError(f"{where}: schema_version {version!r}, this imuedge reads {SCHEMA_VERSION}")
        manifest = from_dict(Manifest, data, where, ModelError)
        _check_consistency(manifest, where)
        return manifest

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
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ModelError(f"{path}: cannot read ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ModelError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: not valid JSON ({exc})") from None
    return Manifest.from_dict(data, str(path))


# --- what is the manifest's own: consistency across fields ----------------------------------------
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
    try:
        recorded = hash_path.read_text(encoding="utf-8").split()
    except UnicodeDecodeError:
        recorded = []  # not a sha256sum line at all: reported below as a mismatch
    actual = sha256_file(directory / MANIFEST_FILE)
    if not recorded or recorded[0] != actual:
        raise ModelError(f"{directory / MANIFEST_FILE}: sha256 {actual[:16]}… does not match {MANIFEST_HASH_FILE} "
                         f"({(recorded or ['nothing'])[0][:16]}…): the manifest was edited after export; re-export, or if "
                         f"the edit is meant, `sha256sum {MANIFEST_FILE} > {MANIFEST_HASH_FILE}`")
