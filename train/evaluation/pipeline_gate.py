"""The one deploy gate of ``imuedge eval``, ``imuedge cv`` and ``imuedge export``: does a learned pipeline beat the
best classical pipeline that can ship by more than the noise of the comparison?

The comparison is paired: both rows scored on the same held-out recordings of the same run (a fold and a seed of a
cross-validation, or one recording of ``eval``). Per unit the improvement is the classical row's metric minus the
learned row's (mean over the unit's recordings). A learned pipeline passes only when it

- wins a majority of the folds (its improvement, averaged over the fold's seeds, is positive on more than half), and
- its mean improvement over every unit (folds × seeds) exceeds twice its standard error (std with one degree of
  freedom over √units) — so a 0.01° lead over two runs, or a lead one fold carries, is not a reason to ship.

Otherwise the simpler pipeline ships, and the words below say why. The baseline is the best *shippable* classical
row (one a model directory can carry: rest calibration or the raw gyro through a filter, VQF 6D/9D), never the
classical calibration ``eval`` fits on the training recordings.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

MARGIN_STANDARD_ERRORS = 2.0


@dataclass(frozen=True)
class PipelineForm:
    form: str  # "model" | "calibration" | "diagonal" | "identity"
    attitude_filter: str  # the runtime's estimator.attitude.filter ("vqf+bias_estimation": VQF with its own bias estimate)
    rest_calibration: bool | None  # None: the checkpoint's own input convention

    @property
    def needs_magnetometer(self) -> bool:
        return self.attitude_filter.startswith("vqf9d")

    @property
    def sensors(self) -> str:
        return "gyro, accelerometer, magnetometer" if self.needs_magnetometer else "gyro, accelerometer"

    @property
    def learned(self) -> bool:
        return self.form != "identity"


# evaluation row (cv.json's and eval's generic names) → what a model directory holds: the checkpoint as trained
# (model), its learned calibration Ĉω alone (calibration: network off), the diagonal of Ĉω alone (diagonal: a
# per-axis scale on the rest-calibrated gyro), or the identity (the runtime's own rest calibration or the raw gyro)
SHIPPABLE = {
    "model": PipelineForm("model", "integrate", None),
    "model+vqf": PipelineForm("model", "vqf", None),
    "model+mahony": PipelineForm("model", "mahony", None),
    "model_ccal_only+vqf": PipelineForm("calibration", "vqf", None),
    "model_cdiag_only+vqf": PipelineForm("diagonal", "vqf", None),
    "rest_calibrated": PipelineForm("identity", "integrate", True),
    "rest_calibrated+vqf": PipelineForm("identity", "vqf", True),
    "raw": PipelineForm("identity", "integrate", False),
    "vqf_6d": PipelineForm("identity", "vqf+bias_estimation", False),
    "raw+vqf": PipelineForm("identity", "vqf", False),
    "mahony": PipelineForm("identity", "mahony", False),
    # VQF 9D: the magnetometer observes heading (a vehicle with one; the runtime refuses vqf9d on a source without)
    "model+vqf9d": PipelineForm("model", "vqf9d", None),
    "model_ccal_only+vqf9d": PipelineForm("calibration", "vqf9d", None),
    "model_cdiag_only+vqf9d": PipelineForm("diagonal", "vqf9d", None),
    "rest_calibrated+vqf9d": PipelineForm("identity", "vqf9d", True),
    "vqf_9d": PipelineForm("identity", "vqf9d+bias_estimation", False),
}
CLASSICAL_PIPELINES = tuple(row for row, form in SHIPPABLE.items() if not form.learned)


def generic_row(method: str, model_name: str) -> str:
    """A model's row under one name whatever the model is called ("ugdn+vqf" → "model+vqf"), as cv.json names it."""
    return "model" + method[len(model_name):] if method.startswith(model_name) else method


def candidate_rows(rows: Iterable[str], magnetometer: bool = True) -> list[str]:
    """The shippable rows among ``rows`` (without the magnetometer's where the vehicle has none)."""
    return [r for r in rows if r in SHIPPABLE and (magnetometer or not SHIPPABLE[r].needs_magnetometer)]


@dataclass(frozen=True)
class PairedUnit:
    """One run's comparison: ``fold`` (a cross-validation fold, or a recording in ``eval``), ``seed`` (None: one run),
    the learned and the classical row's metric on the same held-out recordings."""

    fold: str
    seed: int | None
    learned: float
    classical: float

    @property
    def improvement(self) -> float:
        return self.classical - self.learned


@dataclass(frozen=True)
class GateVerdict:
    row: str
    baseline: str
    metric: str
    learned_mean: float | None  # None: no unit scored both rows
    baseline_mean: float | None
    improvement_mean: float | None  # baseline − learned, mean over units (positive: the learned row is better)
    improvement_standard_error: float | None  # None with one unit: no spread to measure a margin against
    units: int
    folds: int
    folds_won: int
    passes: bool
    reason: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def gate_verdict(row: str, baseline: str, units: Iterable[PairedUnit], metric: str = "total_deg",
                 unit_name: str = "fold") -> GateVerdict:
    """The verdict on ``row`` against ``baseline`` over paired ``units``; ``unit_name`` is what a fold is called in
    the words (``recording`` in ``eval``)."""
    units = list(units)
    if not units:
        return GateVerdict(row, baseline, metric, None, None, None, None, 0, 0, 0, False,
                           f"{row} was not scored on the recordings {baseline} was: no comparison, it does not ship")
    improvements = np.array([u.improvement for u in units])
    by_fold: dict[str, list[float]] = {}
    for u in units:
        by_fold.setdefault(u.fold, []).append(u.improvement)
    folds_won = sum(1 for values in by_fold.values() if np.mean(values) > 0)
    mean = float(improvements.mean())
    se = float(improvements.std(ddof=1) / math.sqrt(len(units))) if len(units) > 1 else None
    majority = folds_won > len(by_fold) / 2
    margin = se is not None and mean > MARGIN_STANDARD_ERRORS * se
    passes = bool(majority and margin)
    learned_mean = float(np.mean([u.learned for u in units]))
    baseline_mean = float(np.mean([u.classical for u in units]))
    plural = "s" if len(by_fold) != 1 else ""
    lead = (f"{row} {learned_mean:.3f} against {baseline} {baseline_mean:.3f} ({metric}): improvement "
            f"{mean:+.3f}" + (f" ± {se:.3f} (standard error over {len(units)} runs)" if se is not None else
                              " from a single run") + f", better on {folds_won} of {len(by_fold)} {unit_name}{plural}")
    if passes:
        return GateVerdict(row, baseline, metric, learned_mean, baseline_mean, mean, se, len(units), len(by_fold),
                           folds_won, True, f"{lead}: margin met, it ships")
    why = []
    if not majority:
        why.append(f"it must be better on more than half of the {unit_name}s")
    if se is None:
        why.append("one run has no spread to measure a margin against")
    elif not margin:
        why.append(f"the improvement must exceed {MARGIN_STANDARD_ERRORS:g} standard errors "
                   f"({MARGIN_STANDARD_ERRORS * se:.3f})")
    return GateVerdict(row, baseline, metric, learned_mean, baseline_mean, mean, se, len(units), len(by_fold),
                       folds_won, False, f"{lead}: margin NOT met ({'; '.join(why)}), {baseline} ships instead")


def best_classical(means: dict[str, float], magnetometer: bool = True) -> str | None:
    """The shippable classical row with the lowest mean among those scored (None: none was)."""
    scored = {r: means[r] for r in candidate_rows(means, magnetometer)
              if not SHIPPABLE[r].learned and math.isfinite(means[r])}
    return min(scored, key=scored.get) if scored else None


def units_from_runs(runs: list[dict[str, Any]], row: str, baseline: str, metric: str = "total_deg") -> list[PairedUnit]:
    """One unit per cross-validation run (fold, seed) that scored both rows: paired on the recordings both scored
    where the run keeps its per-recording figures, else on the run's means."""
    units = []
    for run in runs:
        if "failed" in run:
            continue
        per_recording = run.get("per_recording")
        if per_recording:
            both = [v for v in per_recording.values() if row in v and baseline in v]
            if both:
                units.append(PairedUnit(run["fold"], run.get("seed"), float(np.mean([v[row] for v in both])),
                                        float(np.mean([v[baseline] for v in both]))))
            continue
        rows = run.get(metric, {})
        if row in rows and baseline in rows:
            units.append(PairedUnit(run["fold"], run.get("seed"), float(rows[row]), float(rows[baseline])))
    return units


def units_from_recordings(per_recording: dict[str, dict[str, float]], row: str, baseline: str) -> list[PairedUnit]:
    """``eval``'s units: one per recording that scored both rows (``per_recording``: {recording: {row: metric}})."""
    return [PairedUnit(name, None, v[row], v[baseline]) for name, v in per_recording.items() if row in v and baseline in v]


def learned_verdicts(means: dict[str, float], units_of, magnetometer: bool = True, metric: str = "total_deg",
                     unit_name: str = "fold") -> tuple[str | None, list[GateVerdict]]:
    """(the baseline, a verdict for each learned shippable row) — ``units_of(row, baseline)`` gives the pairs."""
    baseline = best_classical(means, magnetometer)
    if baseline is None:
        return None, []
    learned = sorted((r for r in candidate_rows(means, magnetometer) if SHIPPABLE[r].learned), key=means.get)
    return baseline, [gate_verdict(r, baseline, units_of(r, baseline), metric, unit_name) for r in learned]


def format_verdicts(verdicts: Iterable[dict[str, Any]], title: str) -> str:
    """``title``, then one line per verdict (``GateVerdict.as_dict()``, as cv.json and eval keep them)."""
    lines = [title]
    lines += [f"  {'PASSES' if v['passes'] else 'fails '}  {v['reason']}" for v in verdicts]
    return "\n".join(lines)
