"""``imuedge cv``: folds that never show a model its test or validation group, and a tiny run that trains each
fold from scratch and prints the table (model, model through the filter, Ĉω only, classical rows)."""

import json
import os

import numpy as np
import pytest

pytest.importorskip("torch")

from imuedge.train.cross_validation import bias_clusters, leave_one_group_out, summarize  # noqa: E402


def test_bias_clusters_group_power_ups_and_each_fold_tests_one_group():
    from synthetic import rotating_recording

    recordings = []
    for i, bias_deg_s in enumerate([(0.2, 0.1, -0.2), (0.21, 0.11, -0.21), (0.5, -0.2, -0.25), (-0.1, 0.0, 0.1)]):
        r = rotating_recording(rate_hz=100.0, duration_s=8.0, rest_s=3.0, seed=i, name=f"t{i}")
        r.gyr_rad_s = r.gyr_rad_s + np.deg2rad(bias_deg_s)
        recordings.append(r)
    groups = bias_clusters(recordings, rest_window_s=2.0)
    assert groups == [["t0", "t1"], ["t2"], ["t3"]]
    folds = leave_one_group_out(groups)
    assert [f.test for f in folds] == [("t0", "t1"), ("t2",), ("t3",)]
    assert all(f.validation == () for f in folds)  # validation: the held-out end of each training recording


def test_summary_is_the_mean_and_spread_over_runs_and_per_fold():
    runs = [{"fold": "a", "seed": 0, "total_deg": {"model": 1.0}}, {"fold": "a", "seed": 1, "total_deg": {"model": 3.0}},
            {"fold": "b", "seed": 0, "total_deg": {"model": 5.0}}]
    s = summarize(runs)["model"]
    assert s["mean"] == pytest.approx(3.0) and s["std"] == pytest.approx(np.std([1, 3, 5]))
    assert s["per_fold_mean"] == {"a": 2.0, "b": 5.0}


@pytest.mark.slow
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
        split = json.loads((_task_dir(tmp_path / "cv" / run["fold"], 0) / "metrics.json").read_text())["split"]
        assert split["test"] == run["test"] and split["validation"] == []
        assert not set(run["test"]) & set(split["train"])
        # validation: the held-out end of every training recording, none of the test's
        assert sorted(part.split(" from ")[0] for part in run["validation"]) == sorted(split["train"])
        assert set(run["per_recording"]) == set(run["test"]) and "rest_calibrated+vqf" in run["per_recording"][run["test"][0]]
    # the cross-validation belongs to its settings, and says what its gate ships
    assert result["resolved_config"]["optim"]["steps"] == 2 and len(result["config_sha256"]) == 64
    assert result["gate"]["baseline"] in result["summary"] and result["gate"]["ships"]
    # no magnetometer in these recordings: one verdict, said once
    assert "margin gate (no magnetometer rows)" in table and "ships (no magnetometer rows):" in table
    assert result["gate"] == result["gate_without_magnetometer"] and result["gate"]["ships"]


@pytest.mark.slow
def test_a_rerun_with_other_settings_runs_every_task_and_a_result_that_is_not_its_tasks_is_refused(
        miscalibrated_gyro_dir, tmp_path, capsys):
    from imuedge.cli import main

    config = tmp_path / "cv.yaml"
    config.write_text(json.dumps({
        "task": "gyro", "name": "cv_resume", "data": {"path": str(miscalibrated_gyro_dir), "rest_window_s": 2.0},
        "model": {"kind": "gyro_calibration"}, "loss": {"scales_frames": [16, 32]},
        "optim": {"steps": 2, "batch_sequences": 2, "sequence_frames": 1024, "validate_every_steps": 1}}))
    args = ["cv", "--config", str(config), "--folds", "recordings", "--seeds", "0", "--max-folds", "2", "--out", str(tmp_path / "cv")]

    def tasks_run(extra):
        assert main(args + extra) == 0
        return len([line for line in capsys.readouterr().err.splitlines() if line.startswith("[")])

    assert tasks_run([]) == 2
    assert tasks_run([]) == 0  # the same settings: resumed
    fold = json.loads((tmp_path / "cv" / "cv.json").read_text())["runs"][0]["fold"]
    result_file = _task_dir(tmp_path / "cv" / fold, 0) / "result.json"
    original = result_file.read_text()
    for edit, says in ((lambda r: r["total_deg"].update(model=-5.0), "expected a finite number ≥ 0"),
                       (lambda r: r["total_deg"].update(model="1.0"), "expected a finite number ≥ 0"),
                       (lambda r: r.pop("total_deg") and None, "expected the rows' metrics"),
                       (lambda r: r.update(total_deg=[1.0]), "expected the rows' metrics"),
                       (lambda r: r.update(settings_sha256="0" * 64), "the result of other settings"),
                       (lambda r: [r], "a list, not a task's result")):
        edited = json.loads(original)
        edited = edit(edited) or edited
        result_file.write_text(json.dumps(edited))
        code = main(args)
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if not line.startswith(("resuming", "["))]
        assert code == 2 and len(lines) == 1 and says in lines[0] and "Traceback" not in err, err
    result_file.write_bytes(bytes(range(256)))  # binary damage: no result, the task runs again
    assert tasks_run([]) == 1
    assert tasks_run(["--set", "optim.steps=3"]) == 2  # other settings: every task again


def _task_dir(fold_dir, seed: int):
    """A task's folder: its seed and the hash of its settings."""
    (found,) = fold_dir.glob(f"seed{seed}_*")
    return found


def _tiny_cv_config(data_dir, kind: str = "gyro_calibration"):
    from imuedge.train.config_schema import DataConfig, GyroLossConfig, GyroModelConfig, GyroTrainConfig, OptimConfig

    return GyroTrainConfig(task="gyro", name="cv_tasks", data=DataConfig(path=str(data_dir), rest_window_s=2.0),
                           model=GyroModelConfig(kind=kind), loss=GyroLossConfig(scales_frames=[16, 32]),
                           optim=OptimConfig(steps=3, batch_sequences=2, sequence_frames=1024, validate_every_steps=1))


@pytest.mark.slow
def test_worker_processes_give_the_serial_metrics_and_a_rerun_resumes_only_what_is_missing(miscalibrated_gyro_dir, tmp_path):
    from imuedge.train.cross_validation import Execution, cross_validate, make_folds

    cfg = _tiny_cv_config(miscalibrated_gyro_dir, "ugdn")
    folds = make_folds("recordings", cfg.data.path, cfg.data.rest_window_s)[:2]
    serial = cross_validate(cfg, folds, [0, 1], tmp_path / "serial", progress=lambda _: None)
    lines = []
    parallel = cross_validate(cfg, folds, [0, 1], tmp_path / "workers", progress=lines.append, execution=Execution(workers=2))
    for a, b in zip(serial["runs"], parallel["runs"]):  # same order, same numbers, whatever ran them
        assert (a["fold"], a["seed"]) == (b["fold"], b["seed"])
        assert a["total_deg"].keys() == b["total_deg"].keys()
        for row in a["total_deg"]:
            assert abs(a["total_deg"][row] - b["total_deg"][row]) <= 1e-9, row
    assert len([line for line in lines if line.startswith("[")]) == 4 and "min left" in lines[-1]
    # half-finished folder: two results removed, one torn; the rerun runs exactly those three
    (_task_dir(tmp_path / "workers" / folds[0].name, 0) / "result.json").unlink()
    (_task_dir(tmp_path / "workers" / folds[1].name, 1) / "result.json").unlink()
    (_task_dir(tmp_path / "workers" / folds[1].name, 0) / "result.json").write_text('{"fold": ')
    kept = _task_dir(tmp_path / "workers" / folds[0].name, 1) / "result.json"
    kept_before = kept.stat().st_mtime_ns
    lines.clear()
    resumed = cross_validate(cfg, folds, [0, 1], tmp_path / "workers", progress=lines.append)
    assert lines[0].startswith("resuming: 1 of 4 tasks") and len([x for x in lines if x.startswith("[")]) == 3
    assert kept.stat().st_mtime_ns == kept_before
    assert resumed["summary"] == parallel["summary"]


@pytest.mark.slow
def test_a_task_that_fails_is_reported_with_its_error_and_the_rest_still_summarised(miscalibrated_gyro_dir, tmp_path):
    import dataclasses

    from imuedge.train.cross_validation import Fold, cross_validate, format_cv, make_folds

    cfg = _tiny_cv_config(miscalibrated_gyro_dir)
    good = make_folds("recordings", cfg.data.path, cfg.data.rest_window_s)[0]
    bad = dataclasses.replace(good, name="9_missing", test=("no_such_recording",))
    result = cross_validate(cfg, [good, bad], [0], tmp_path / "cv", progress=lambda _: None)
    assert [f["fold"] for f in result["failed"]] == ["9_missing"] and "no_such_recording" in result["failed"][0]["error"]
    assert result["summary"]["rest_calibrated"]["runs"] == 1
    assert "FAILED 9_missing seed 0" in format_cv(result)
    assert isinstance(bad, Fold)


def _spawned_worker_pids() -> list[int]:
    """This process's children that are multiprocessing workers (spawned: their command line says spawn_main)."""
    from process_killer import process_ids

    return process_ids(lambda parent, cmdline: parent == os.getpid() and b"spawn_main" in cmdline)


@pytest.mark.slow
def test_a_worker_process_killed_mid_task_is_run_again_and_gives_the_serial_metrics(miscalibrated_gyro_dir, tmp_path):
    from process_killer import killing_one

    from imuedge.train.cross_validation import Execution, cross_validate, make_folds

    cfg = _tiny_cv_config(miscalibrated_gyro_dir)
    folds = make_folds("recordings", cfg.data.path, cfg.data.rest_window_s)[:2]
    serial = cross_validate(cfg, folds, [0], tmp_path / "serial", progress=lambda _: None)
    a_task_has_saved_its_model = lambda: bool(list((tmp_path / "workers").glob("*/seed0_*")))  # noqa: E731
    with killing_one(_spawned_worker_pids, ready=a_task_has_saved_its_model) as killed:
        result = cross_validate(cfg, folds, [0], tmp_path / "workers", progress=lambda _: None,
                                execution=Execution(workers=2))
    assert len(killed) == 1 and result["failed"] == []
    assert result["summary"] == serial["summary"]


def test_the_table_names_each_folds_recordings_whole():
    from imuedge.train.cross_validation import format_cv

    folds = [{"name": "0_1_undisturbed_slow", "test": ["1_undisturbed_slow_rotation_A"]},
             {"name": "1_4_undisturbed_fast", "test": ["4_undisturbed_fast_rotation_A", "4_undisturbed_fast_rotation_B"]}]
    long_row = "model_cdiag_only+vqf9d+bias_estimation"
    summary = {long_row: {"mean": 2.0, "std": 0.5, "runs": 2, "per_fold_mean": {"0_1_undisturbed_slow": 1.5,
                                                                               "1_4_undisturbed_fast": 2.5}}}
    text = format_cv({"summary": summary, "folds": folds, "seeds": [0], "config": "x", "metric": "total_deg"})
    lines = text.splitlines()
    assert lines[1].split()[-2:] == ["fold", "1"] and lines[2].startswith(long_row + " ")
    assert len(lines[1]) == len(lines[2])  # the long pipeline name does not push its row out of the columns
    assert "fold 1 (1_4_undisturbed_fast): held out 4_undisturbed_fast_rotation_A, 4_undisturbed_fast_rotation_B" in text
