"""Which nodes to quantize, chosen by measurement: int8 where it pays, float where it does not.

Each candidate is a set of node kinds the graph holds — Conv as static QDQ (uint8 activations, int8 per-channel
weights: onnxruntime fuses it into QLinearConv), MatMul/Gemm/LSTM dynamically (int8 weights, activations
quantized per call) — quantized from onnxruntime's pre-processed graph (``quant_pre_process``: shape inference
and graph optimisation, what its quantizer expects). Each is scored on this machine by

- its T = 1 step time beside the float step's, the two interleaved round after round (the machine moves: a ratio
  measured side by side is what holds), and
- its downstream metric on the test frames (AOE of the integrated corrected rate for gyro models, position RMSE of
  the composed increments for DPI-LSTM, as ``imuedge eval`` and ``imuedge parity`` score them) beside float's.

A candidate qualifies when its metric is within ``METRIC_TOLERANCE`` of float's. The int8 file is the fastest
qualifying candidate where one is faster than float — and int8 becomes the default precision — otherwise the
smallest qualifying one (what int8 buys there is size, and kernels another CPU may run faster: ``imuedge verify``
times both on the vehicle), with float the default.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import platform
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx

from imuedge.core.manifest import Precision, PrecisionChoice
from imuedge.core.model_directory import ModelDirectory
from imuedge.core.onnx_session import open_session
from imuedge.core.progress import Progress
from imuedge.core.stateful_step import StatefulStep

STATIC_KINDS = ("Conv",)
DYNAMIC_KINDS = ("MatMul", "Gemm", "LSTM")
METRIC_TOLERANCE = 0.05  # int8's metric within 5 % of float's
_TIMING_ROUNDS, _CALLS_PER_ROUND = 7, 1500
_TIE = 0.05  # step times this close are one speed


@dataclass
class Candidate:
    static_ops: tuple[str, ...]
    dynamic_ops: tuple[str, ...]
    path: Path
    step_us: float = float("nan")
    metric: float = float("nan")
    size_bytes: int = 0
    within_bound: bool = True  # its T = 1 step within the int8 quality bound on the golden frames

    @property
    def label(self) -> str:
        return "+".join([*(f"{op}(static)" for op in self.static_ops), *(f"{op}(dynamic)" for op in self.dynamic_ops)])


def with_named_optional_outputs(source: Path, target: Path) -> Path:
    """A copy whose omitted optional outputs (an LSTM's Y, named '') carry names: onnxruntime's symbolic shape
    inference, which ``quant_pre_process`` runs, takes '' for one tensor and calls the graph cyclic."""
    model = onnx.load(source)
    for index, node in enumerate(model.graph.node):
        for slot, name in enumerate(node.output):
            if name == "":
                node.output[slot] = f"{node.name or node.op_type}_{index}_unused_output_{slot}"
    onnx.save(model, target)
    return target


def preprocessed(float_path: Path, work: Path) -> Path:
    """onnxruntime's pre-processing before quantization, on a copy of the float step."""
    from onnxruntime.quantization import quant_pre_process

    named = with_named_optional_outputs(float_path, work / f"{float_path.stem}.named.onnx")
    target = work / f"{float_path.stem}.pre.onnx"
    quant_pre_process(str(named), str(target))
    return target


# node kinds onnxruntime has no integer kernel for (GRU has no int8 op in onnxruntime 1.32): they stay float
FLOAT_ONLY_KINDS = {"GRU": "onnxruntime has no integer GRU", "LayerNormalization": "onnxruntime has no integer LayerNorm"}


def float_only_kinds(float_path: Path) -> dict[str, str]:
    """{node kind the graph holds that stays float in every int8 file: why}."""
    present = {node.op_type for node in onnx.load(float_path).graph.node}
    return {k: why for k, why in FLOAT_ONLY_KINDS.items() if k in present}


def candidate_op_sets(float_path: Path) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """(static ops, dynamic ops) for every set of the quantizable node kinds the graph holds; the first, empty,
    is the pre-processed float graph (what the int8 file is where no set keeps the metric)."""
    present = {node.op_type for node in onnx.load(float_path).graph.node}
    kinds = [k for k in (*STATIC_KINDS, *DYNAMIC_KINDS) if k in present]
    sets = []
    for size in range(len(kinds) + 1):
        for chosen in itertools.combinations(kinds, size):
            sets.append((tuple(k for k in chosen if k in STATIC_KINDS), tuple(k for k in chosen if k in DYNAMIC_KINDS)))
    return sets


class _AlreadyQuantizedNote(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Please check if the model is already quantized")


@contextlib.contextmanager
def _without_already_quantized_note(after_static_pass: bool):
    """onnxruntime's quantizer warns on the root logger whenever the graph holds QDQ nodes. The dynamic pass runs on
    the static pass's QDQ graph by design, so that note is ours, not the user's: kept off the log (only then)."""
    if not after_static_pass:
        yield
        return
    note = _AlreadyQuantizedNote()
    logging.getLogger().addFilter(note)
    try:
        yield
    finally:
        logging.getLogger().removeFilter(note)


def quantize_step(source: Path, target: Path, feeds: list[dict], static_ops: tuple[str, ...],
                  dynamic_ops: tuple[str, ...]) -> Path:
    """``source`` (pre-processed) → ``target`` with ``static_ops`` as static QDQ (calibrated on ``feeds``) and
    ``dynamic_ops`` dynamically quantized."""
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_dynamic, quantize_static

    class _Feeds(CalibrationDataReader):
        def __init__(self):
            self._it = iter(feeds)

        def get_next(self):
            return next(self._it, None)

    static_path = target.with_suffix(".static.tmp")
    current = source
    try:
        if static_ops:  # an empty list would make quantize_static quantize every operator it knows
            quantize_static(str(source), str(static_path), _Feeds(), quant_format=QuantFormat.QDQ,
                            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, per_channel=True,
                            op_types_to_quantize=list(static_ops))
            current = static_path
        if dynamic_ops:
            with _without_already_quantized_note(bool(static_ops)):
                quantize_dynamic(str(current), str(target), op_types_to_quantize=list(dynamic_ops),
                                 weight_type=QuantType.QInt8)
        elif static_ops:
            current.replace(target)
        else:  # nothing to quantize: the pre-processed float graph itself
            shutil.copyfile(source, target)
    finally:
        static_path.unlink(missing_ok=True)
    return target


def interleaved_step_us(directory: ModelDirectory, paths: dict[str, Path]) -> dict[str, float]:
    """Median µs per T = 1 step of each file, measured round after round in turn (each round's median, then the
    median over rounds): a machine that slows down slows every file alike."""
    steps = {}
    for label, path in paths.items():
        step = StatefulStep(open_session(path), directory.manifest, 1)
        step.frames[:] = np.random.default_rng(0).normal(0.0, 0.3, step.frames.shape)
        steps[label] = step.run
    rounds: dict[str, list[float]] = {label: [] for label in steps}
    progress = Progress(f"quantize: timing {len(steps)} step files in turn", total=_TIMING_ROUNDS, unit=" rounds")
    for _ in range(_TIMING_ROUNDS):
        progress.advance()
        for label, run in steps.items():
            for _ in range(100):
                run()
            took = np.empty(_CALLS_PER_ROUND)
            for i in range(_CALLS_PER_ROUND):
                began = time.perf_counter_ns()
                run()
                took[i] = time.perf_counter_ns() - began
            rounds[label].append(float(np.median(took)) / 1e3)
    return {label: float(np.median(values)) for label, values in rounds.items()}


def choose(float_us: float, float_metric: float, metric_name: str, candidates: list[Candidate]) -> tuple[Candidate, PrecisionChoice]:
    """The int8 file to write and the default precision, with the measurement behind them."""
    def change(c: Candidate) -> float:
        return (c.metric - float_metric) / abs(float_metric) if float_metric else 0.0

    quantized = [c for c in candidates if c.static_ops or c.dynamic_ops]
    qualifying = [c for c in quantized if abs(change(c)) <= METRIC_TOLERANCE and c.within_bound]
    faster = [c for c in qualifying if c.step_us <= float_us]
    if faster:
        # sets within 5 % of the fastest are a tie on a machine that moves: the one closest to float's metric wins
        fastest_us = min(c.step_us for c in faster)
        chosen = min((c for c in faster if c.step_us <= (1.0 + _TIE) * fastest_us), key=lambda c: abs(change(c)))
        default = Precision.INT8
        why = "faster than float"
    else:
        # what int8 can buy here is size: the smallest file that keeps the metric — the float graph itself (said
        # so) where quantizing adds more than it saves or every set moves the metric
        unquantized = next(c for c in candidates if not (c.static_ops or c.dynamic_ops))
        chosen = min([*qualifying, unquantized], key=lambda c: c.size_bytes)
        default = Precision.FLOAT
        if chosen is unquantized:
            why = ("no int8 node set is faster than float, none keeps the metric in a smaller file" if qualifying else
                   f"every int8 node set moves the metric by more than {METRIC_TOLERANCE:.0%} or leaves the int8 "
                   "quality bound")
            why += ": nothing is quantized, the int8 file is the float graph"
        else:
            why = "no int8 node set is faster than float here: the int8 file is the smallest that keeps the metric"
    reason = (f"{why}; int8 ({chosen.label or 'no node'}) T1 step {chosen.step_us:.1f} µs = {chosen.step_us / float_us:.2f}x "
              f"float {float_us:.1f} µs, {metric_name} {chosen.metric:.4g} vs float {float_metric:.4g} ({change(chosen):+.2%})")
    rows = tuple({"static_qdq_ops": list(c.static_ops), "dynamic_ops": list(c.dynamic_ops), "step_us": c.step_us,
                  "float_step_us": float_us, "ratio_vs_float": c.step_us / float_us, metric_name: c.metric,
                  f"float_{metric_name}": float_metric, "relative_change": change(c), "size_bytes": c.size_bytes,
                  "within_int8_bound": c.within_bound, "qualifies": c in qualifying, "chosen": c is chosen}
                 for c in candidates)
    machine = f"{platform.machine()} {platform.processor() or platform.platform()}".strip()
    return chosen, PrecisionChoice(default=default, reason=reason, measured_on=machine, metric=metric_name, candidates=rows)


def score_candidates(directory: ModelDirectory, float_path: Path, candidates: list[Candidate],
                     metric_of: Callable[[Path], float]) -> tuple[float, float]:
    """Fills each candidate's step time, metric and size; returns float's (step µs, metric)."""
    times = interleaved_step_us(directory, {"float": float_path, **{c.label: c.path for c in candidates}})
    with Progress("quantize: scoring candidates on the test recordings", total=len(candidates) + 1) as progress:
        for c in candidates:
            c.step_us, c.metric, c.size_bytes = times[c.label], metric_of(c.path), c.path.stat().st_size
            progress.advance(c.label)
        float_metric = metric_of(float_path)
        progress.advance("float")
    return times["float"], float_metric


def describe(choice: PrecisionChoice) -> list[str]:
    lines = [f"precision: {choice.default.value} by default — {choice.reason} (measured on {choice.measured_on})"]
    for row in choice.candidates:
        ops = "+".join([*row["static_qdq_ops"], *row["dynamic_ops"]]) or "nothing (float graph)"
        lines.append(f"  {'*' if row['chosen'] else ' '} {ops:22s} {row['step_us']:7.1f} µs ({row['ratio_vs_float']:.2f}x float) "
                     f"{choice.metric} {row[choice.metric]:.4g} ({row['relative_change']:+.2%}) {row['size_bytes'] / 1e3:.0f} kB")
    return lines
