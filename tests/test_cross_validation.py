"""``imuedge cv``: folds that never show a model its test or validation group, and a tiny run that trains each
fold from scratch and prints the table (model, model through the filter, Ĉω only, classical rows)."""

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from imuedge.train.cross_validation import bias_clusters, leave_one_group_out, summarize  # noqa: E402


def test_bias_clusters_group_power_ups_and_each_fold_validates_on_another_group():
    from synthetic import rotating_recording

    recordings = []
    for i, bias_deg_s in enumerate([(0.2, 0.1, -0.2), (0.21, 0.11, -0.21), (0.5, -0.2, -0.25), (-0.1, 0.0, 0.1)]):
        r = rotating_recording(rate_hz=100.0, duration_s=8.0, rest_s=3.0, seed=i, name=f"t{i}")
        r.gyr_rad_s = r.gyr_rad_s + np.deg2rad(bias_deg_s)
        recordings.append(r)
    groups = bias_clusters(recordings, rest_window_s=2.0)
    assert groups == [["t0", "t1"], ["t2"], ["t3"]]
    for fold in leave_one_group_out(groups):
        assert not set(fold.test) & set(fold.validation)


def test_summary_is_the_mean_and_spread_over_runs_and_per_fold():
    runs = [{"fold": "a", "seed": 0, "total_deg": {"model": 1.0}}, {"fold": "a", "seed": 1, "total_deg": {"model": 3.0}},
            {"fold": "b", "seed": 0, "total_deg": {"model": 5.0}}]
    s = summarize(runs)["model"]
    assert s["mean"] == pytest.approx(3.0) and s["std"] == pytest.approx(np.std([1, 3, 5]))
    assert s["per_fold_mean"] == {"a": 2.0, "b": 5.0}


def test_a_tiny_cross_validation_trains_each_fold_and_prints_its_table(miscalibrated_gyro_dir, tmp_path, capsys):
    from imuedge.cli import main

    config = tmp_path / "cv.yaml"
    config.write_text(json.dumps({
        "task": "gyro", "name": "cv_smoke", "data": {"path": str(miscalibrated_gyro_dir), "rest_window_s": 2.0},
        "model": {"kind": "ugdn"}, "loss": {"scales_frames": [16, 32]},
        "optim": {"steps": 2, "batch_sequences": 2, "sequence_frames": 1024, "validate_every_steps": 1}}))
    assert main(["cv", "--config", str(config), "--folds", "recordings", "--seeds", "0", "--max-folds", "2",
                 "--out", str(tmp_path / "cv")]) == 0
    table = capsys.readouterr().out
    assert "2 folds × 1 seeds" in table
    for row in ("model ", "model+vqf", "model_ccal_only+vqf", "rest_calibrated ", "vqf_6d"):
        assert row in table, row
    result = json.loads((tmp_path / "cv" / "cv.json").read_text())
    assert [len(r["test"]) for r in result["runs"]] == [1, 1]
    for run in result["runs"]:  # the fold's test recording was never trained or validated on (the checkpoint's split)
        split = json.loads((tmp_path / "cv" / run["fold"] / "seed0" / "metrics.json").read_text())["split"]
        assert split["test"] == run["test"] and split["validation"] == run["validation"]
        assert not set(run["test"]) & (set(split["train"]) | set(split["validation"]))
