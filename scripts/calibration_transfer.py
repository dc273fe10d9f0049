"""Does a linear gyro calibration fitted on some BROAD power-ups transfer to another? Per leave-one-power-up-out
fold and seed: Δ = C − I fitted on the fold's training power-ups (train/gyro/classical_calibration.py: the denoisers'
loss, no early stopping), and the held-out power-up's total error through VQF (bias estimation off) with the rest-
calibrated gyro, with C, with only Δ's symmetric part (scale, non-orthogonality) and with only its antisymmetric
part (a rotation of the sensor axes). Prints a table and the spread of Δ per entry over seeds and over folds.

    python scripts/calibration_transfer.py ../shared/data/broad --seeds 0 1 2 --json out/calibration_transfer.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from imuedge.train.cross_validation import bias_clusters, leave_one_group_out
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.evaluate_trained_models import FUSED_ROWS
from imuedge.train.evaluation.classical_baselines import fused_from_reference
from imuedge.train.evaluation.metrics import orientation_errors_deg
from imuedge.train.gyro.classical_calibration import fit_linear_calibration
from imuedge.train.training_data import model_input

REST_WINDOW_S = 2.0


def fused_total_deg(recordings, rates_of) -> float:
    errors = []
    for r in recordings:
        q = fused_from_reference(r, rates_of(r), FUSED_ROWS["vqf"])
        errors.append(orientation_errors_deg(q, r.quat_ref, r.eval_mask & r.ref_valid)["total_deg"])
    return float(np.mean(errors))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("data")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    recordings = {r.name: r for r in iter_recordings(args.data)}
    inputs = {n: model_input(r, True, REST_WINDOW_S).imu for n, r in recordings.items()}
    folds = leave_one_group_out(bias_clusters(list(recordings.values()), REST_WINDOW_S))
    rows, deltas = [], {}
    for fold in folds:
        held_out = [recordings[n] for n in fold.test]
        train = [r for n, r in recordings.items() if n not in set(fold.test) | set(fold.validation)]
        rest = fused_total_deg(held_out, lambda r: inputs[r.name][:, :3])
        for seed in args.seeds:
            c = fit_linear_calibration(train, True, REST_WINDOW_S, [256, 512, 1024], 0.005, seed=seed).c
            delta = c - np.eye(3)
            parts = {"full": delta, "symmetric": (delta + delta.T) / 2, "antisymmetric": (delta - delta.T) / 2}
            scores = {k: fused_total_deg(held_out, lambda r, d=d: inputs[r.name][:, :3] @ (np.eye(3) + d).T)
                      for k, d in parts.items()}
            rows.append({"fold": fold.name, "seed": seed, "rest_calibrated+vqf": rest, **{f"{k}+vqf": v for k, v in scores.items()},
                         "delta": delta.tolist()})
            deltas[(fold.name, seed)] = delta
            print(f"{fold.name[:22]:22s} seed {seed}: rest {rest:.2f}  C {scores['full']:.2f}  sym {scores['symmetric']:.2f}  "
                  f"antisym {scores['antisymmetric']:.2f}  Δ {np.round(delta, 4).tolist()}", flush=True)
    stack = lambda keys: np.array([deltas[k] for k in keys])  # noqa: E731
    over_seeds = np.mean([stack([(f.name, s) for s in args.seeds]).std(axis=0) for f in folds], axis=0)
    over_folds = stack([(f.name, args.seeds[0]) for f in folds]).std(axis=0)
    print("Δ std over seeds (mean over folds), per entry:", np.round(over_seeds, 5).tolist())
    print("Δ std over folds (seed", args.seeds[0], "), per entry:", np.round(over_folds, 5).tolist())
    for key in ("rest_calibrated+vqf", "full+vqf", "symmetric+vqf", "antisymmetric+vqf"):
        print(f"mean over folds and seeds, {key}: {np.mean([r[key] for r in rows]):.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "delta_std_over_seeds": over_seeds.tolist(), "delta_std_over_folds": over_folds.tolist()}, f, indent=1)


if __name__ == "__main__":
    main()
