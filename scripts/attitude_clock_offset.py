"""Which clock suits a dataset's IMU: every evaluation row gives the attitude at sample k from the samples before k;
this scores the same rows as if sample k were included (the estimate one sample on), over every recording.

    python scripts/attitude_clock_offset.py ../shared/data/broad --rest-window-s 3

Per recording and in the mean: the rest-calibrated gyro (the raw gyro where the recording does not start at rest)
integrated open loop and through VQF 6D (bias estimation off), total error (degrees), both clocks.
"""

from __future__ import annotations

import argparse

import numpy as np

from imuedge.core.rest_calibration import check_rest
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.evaluate_trained_models import FUSED_ROWS
from imuedge.train.evaluation.classical_baselines import fused_from_reference, integrate_from_reference
from imuedge.train.evaluation.metrics import orientation_errors_deg


def _total_deg(q: np.ndarray, recording, mask: np.ndarray) -> float:
    errors = orientation_errors_deg(q, recording.quat_ref, mask)
    return float(errors.get("total_deg", errors["aoe_deg"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data")
    parser.add_argument("--rest-window-s", type=float, default=2.0)
    args = parser.parse_args()
    rows: dict[str, list[tuple[float, float]]] = {"integrate": [], "vqf": []}
    for r in iter_recordings(args.data):
        rest = check_rest(r, args.rest_window_s)
        gyr = r.gyr_rad_s - rest.gyro_bias_rad_s if rest.at_rest else r.gyr_rad_s
        mask = r.eval_mask & r.ref_valid
        one_on = mask.copy()
        one_on[-1] = False
        k0 = r.first_valid_index()
        estimates = {"integrate": integrate_from_reference(r, gyr, k0), "vqf": fused_from_reference(r, gyr, FUSED_ROWS["vqf"])}
        cells = []
        for name, q in estimates.items():
            with_k = np.full_like(q, np.nan)
            with_k[:-1] = q[1:]  # the estimate after sample k, scored at k
            rows[name].append((_total_deg(q, r, mask), _total_deg(with_k, r, one_on)))
            cells.append(f"{name} {rows[name][-1][0]:.3f} → {rows[name][-1][1]:.3f}")
        print(f"{r.name:48s} {'rest' if rest.at_rest else 'raw '}  " + "   ".join(cells), flush=True)
    for name, values in rows.items():
        v = np.array(values)
        print(f"mean {name}: samples before k {v[:, 0].mean():.3f}°, sample k included {v[:, 1].mean():.3f}° "
              f"(better on {(v[:, 1] < v[:, 0]).sum()} of {len(v)})")


if __name__ == "__main__":
    main()
