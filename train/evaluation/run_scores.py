"""What a vehicle run sent, scored against a reference recording with ``imuedge eval``'s metrics (numpy only).

The run's recording (``log.recording`` / ``log.mcap``, or ``imuedge replay``'s) has one row per sample the runtime
processed, each with its ``sample_index``; the reference (the replayed log, or a logger beside the vehicle at the
same rate) is put on those rows by index: run row with sample_index s ↔ reference sample s + ``offset_samples``.

Scored rows are the ones whose output went out on the wire (``sent``), where the reference is valid and in its
evaluation mask. The runtime starts its attitude where it can (level from the accelerometer, heading 0, unless
``estimator.initial_quat_wxyz`` sets it), so its heading is rotated once about the world vertical to the
reference's at the first scored row — ``imuedge eval``'s alignment of an estimate that cannot start from the
reference; a run started from the reference needs no rotation and scores as eval's row of its pipeline does.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.recording import Recording
from imuedge.core.rotations import (
    error_quat_world,
    heading_inclination_rad,
    quat_about_z,
    quat_conjugate,
    quat_heading_rad,
    quat_multiply,
    quat_rotate,
)
from imuedge.train.evaluation.alignment import align_heading_at
from imuedge.train.evaluation.metrics import ape_translation_m, orientation_errors_deg


class NothingToScore(DataError):
    """The reference and the run share no scored row (the run is too short, or its outputs fall outside the
    reference's evaluation mask): the page is still written, saying so."""


RATE_TOLERANCE = 0.01  # index alignment needs both at one rate: 1 % (a sensor's clock, not another setting)


@dataclass
class ScoredRun:
    """The run's rows with the reference beside them and what the metrics said."""

    t_s: np.ndarray  # (N,) the run's sample times
    quat_ref: np.ndarray  # (N, 4) the reference on the run's rows (NaN where it has none)
    pos_ref_m: np.ndarray | None
    scored: np.ndarray  # (N,) bool: the rows the errors are over
    quat_aligned: np.ndarray  # (N, 4) the run's attitude, its heading aligned at the first scored row
    heading_offset_deg: float  # the rotation that alignment applied
    errors_deg: dict[str, np.ndarray]  # per row: total, heading, inclination (NaN off the scored rows)
    attitude: dict[str, float]  # eval's orientation_errors_deg over the scored rows
    position: dict[str, float] | None  # APE of pos_aligned_m
    pos_aligned_m: np.ndarray | None  # the run's track turned by the heading alignment, moved onto the reference


def reference_on_run_rows(run: Recording, reference: Recording, offset_samples: int = 0
                          ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """(quat_ref, pos_ref_m or None, usable) of ``reference`` on each of ``run``'s rows, by sample index."""
    if reference.quat_ref is None or not reference.ref_valid.any():
        raise DataError(f"{reference.name}: has no valid reference orientation to score the run against")
    if abs(reference.rate_hz - run.rate_hz) > RATE_TOLERANCE * run.rate_hz:
        raise DataError(f"{reference.name} is at {reference.rate_hz:g} Hz and the run at {run.rate_hz:g} Hz: rows are "
                        "put side by side by sample index, so give a reference at the run's rate (imuedge convert "
                        "--rate, or the log the run replayed)")
    index = run_sample_index(run) + offset_samples
    inside = (index >= 0) & (index < reference.n_samples)
    at = np.clip(index, 0, reference.n_samples - 1)
    quat = np.where(inside[:, None], reference.quat_ref[at], np.nan)
    pos = None if reference.pos_ref_m is None else np.where(inside[:, None], reference.pos_ref_m[at], np.nan)
    usable = inside & reference.ref_valid[at] & reference.eval_mask[at]
    if not usable.any():
        evaluated = np.flatnonzero(reference.ref_valid & reference.eval_mask)
        raise NothingToScore(f"no row of {run.name} is on a valid, evaluated reference sample of {reference.name}: the "
                             f"run's sample indices {int(index[0])}…{int(index[-1])}, the reference evaluated on "
                             f"samples {int(evaluated[0])}…{int(evaluated[-1])} of {reference.n_samples}"
                             if evaluated.size else f"{reference.name} has no evaluated sample (its eval_mask)")
    return quat, pos, usable


def run_sample_index(run: Recording) -> np.ndarray:
    if "sample_index" not in run.extras or "quat_out" not in run.extras:
        raise DataError(f"{run.name}: not a run's recording (no sample_index / quat_out): give the .imurec.npz or "
                        ".mcap that imuedge run, replay or recover wrote")
    return np.asarray(run.extras["sample_index"], float).round().astype(np.int64)


def run_with_reference(run: Recording, reference: Recording, offset_samples: int = 0) -> Recording:
    """The run's own inputs (what the runtime read, on its clock) with the reference on its rows, evaluated where
    an output was sent: the recording ``imuedge eval`` / ``baselines`` score exactly what the vehicle saw on."""
    quat_ref, pos_ref, usable = reference_on_run_rows(run, reference, offset_samples)
    sent = np.asarray(run.extras.get("sent", np.ones(run.n_samples)), bool)
    valid = np.isfinite(quat_ref).all(axis=1)
    return replace(run, name=f"{run.name}+{reference.name}", quat_ref=quat_ref, pos_ref_m=pos_ref, ref_valid=valid,
                   eval_mask=usable & sent, meta={**reference.meta, **run.meta, "reference": reference.name,
                                                   "reference_offset_samples": offset_samples})


def score_run(run: Recording, reference: Recording, offset_samples: int = 0) -> ScoredRun:
    quat_ref, pos_ref, usable = reference_on_run_rows(run, reference, offset_samples)
    quat_out = np.asarray(run.extras["quat_out"], float)
    sent = np.asarray(run.extras.get("sent", np.ones(run.n_samples)), bool)
    scored = usable & sent & np.isfinite(quat_out).all(axis=1)
    if not scored.any():
        raise NothingToScore(f"no row of {run.name} with a valid, evaluated reference in {reference.name} was sent "
                             f"({int(sent.sum())} outputs sent of {run.n_samples} rows)")
    first = int(np.flatnonzero(scored)[0])
    aligned = align_heading_at(quat_out, quat_ref, first)
    offset = float(np.rad2deg(quat_heading_rad(quat_multiply(quat_ref[first], quat_conjugate(quat_out[first])))))
    reference_or_identity = np.where(np.isfinite(quat_ref), quat_ref, 1.0)  # off the scored rows: set NaN below
    total, heading, inclination = heading_inclination_rad(error_quat_world(aligned, reference_or_identity))
    per_row = {name: np.where(scored, np.rad2deg(v), np.nan)
               for name, v in (("total", total), ("heading", heading), ("inclination", inclination))}
    pos_aligned = _aligned_track(run, pos_ref, first, np.deg2rad(offset))
    position = (None if pos_aligned is None else
                ape_translation_m(pos_aligned, pos_ref, scored & np.isfinite(pos_aligned).all(axis=1)))
    return ScoredRun(t_s=run.t_s, quat_ref=quat_ref, pos_ref_m=pos_ref, scored=scored, quat_aligned=aligned,
                     heading_offset_deg=offset, errors_deg=per_row,
                     attitude=orientation_errors_deg(aligned, quat_ref, scored), position=position,
                     pos_aligned_m=pos_aligned)


def _aligned_track(run: Recording, pos_ref: np.ndarray | None, first: int, heading_offset_rad: float
                   ) -> np.ndarray | None:
    """The run's positions in the reference's frame: turned about the vertical by the attitude's heading alignment
    (the runtime's world has its own heading) and moved onto the reference at the first scored row."""
    pos_out = run.extras.get("position_out_m")
    if pos_ref is None or pos_out is None:
        return None
    pos_out = np.asarray(pos_out, float)
    if not (np.isfinite(pos_ref[first]).all() and np.isfinite(pos_out[first]).all()):
        return None
    turned = quat_rotate(quat_about_z(heading_offset_rad), pos_out - pos_out[first])
    return turned + pos_ref[first]
