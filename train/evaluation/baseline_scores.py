"""What a user gets without the model, on the model's own test recordings, in the model's own metric: recorded
in the checkpoint at training time, so ``imuedge export``'s deploy gate can compare without the data.

Gyro models: open-loop AOE of the rest-calibrated gyro where the recording starts at rest, else of the raw gyro
(what the model's input conventions make the natural alternative). DPI-LSTM: its evaluation already scores the
INS baselines on the same windows (``metrics.test_all_methods``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import check_rest
from imuedge.train.evaluation.classical_baselines import integrate_from_reference
from imuedge.train.evaluation.metrics import orientation_errors_deg

GYRO_GATE_METRIC = "aoe_deg"
DPI_GATE_METRIC = "rmse"  # position RMSE per axis (the DPI-LSTM tables' figure)


def gyro_baseline_scores(recordings: list[Recording], rest_window_s: float) -> dict[str, Any]:
    """{"rest_calibrated_or_raw": mean metrics, "per_recording": {name: method}, "per_recording_values": {name: the
    gate metric}} over ``recordings`` (the last: so export's gate can pair the model and the baseline per recording)."""
    rows, methods = [], {}
    for r in recordings:
        rest = check_rest(r, rest_window_s)
        gyr = r.gyr_rad_s - rest.gyro_bias_rad_s if rest.at_rest else r.gyr_rad_s
        methods[r.name] = "rest_calibrated" if rest.at_rest else "raw"
        q = integrate_from_reference(r, gyr, r.first_valid_index())
        rows.append(orientation_errors_deg(q, r.quat_ref, r.eval_mask & r.ref_valid))
    keys = [k for k in rows[0] if k != "n_samples"]
    return {"rest_calibrated_or_raw": {k: float(np.mean([row[k] for row in rows])) for k in keys}, "per_recording": methods,
            "per_recording_values": {r.name: float(row[GYRO_GATE_METRIC]) for r, row in zip(recordings, rows)}}
