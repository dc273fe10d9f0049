"""The deploy gate: export refuses a model that is worse than the no-model baseline on its own test recordings
(unless --allow-worse, and then says so in the manifest); a model that beats it exports with the verdict."""

import json

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("onnx")

from imuedge.core.errors import ModelError  # noqa: E402


def _checkpoint_dir(tmp_path, model_aoe: float, baseline_aoe: float):
    from imuedge.train.checkpoint import save_model_dir
    from imuedge.train.models import build_model

    model = build_model("ugdn", {})
    save_model_dir(tmp_path / "m", model, {}, {
        "config": {"data": {}}, "split": {"test": ["a"]},
        "inputs": {"rate_hz": 100.0, "rest_calibration": True, "receptive_field_frames": 133},
        "metrics": {"test": {"aoe_deg": model_aoe},
                    "test_baselines": {"rest_calibrated_or_raw": {"aoe_deg": baseline_aoe}}}})
    return tmp_path / "m"


def test_a_model_worse_than_rest_calibration_is_refused_and_leaves_no_directory(tmp_path):
    from imuedge.export.export_model_dir import export_model_dir

    with pytest.raises(ModelError, match="aoe_deg 3.99 is worse than rest_calibrated_or_raw 2.83"):
        export_model_dir(_checkpoint_dir(tmp_path, 3.99, 2.83), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_allow_worse_exports_it_and_the_manifest_says_so(tmp_path):
    from imuedge.cli import main
    from imuedge.core.model_directory import open_model_directory

    assert main(["export", "--model", str(_checkpoint_dir(tmp_path, 3.99, 2.83)), "--out", str(tmp_path / "out"),
                 "--allow-worse", "--chunks", "1"]) == 0
    gate = open_model_directory(tmp_path / "out").manifest.deploy_gate
    assert not gate.passes and gate.exported_anyway and np.isclose(gate.model_value, 3.99)
    assert json.loads((tmp_path / "out" / "manifest.json").read_text())["deploy_gate"]["baseline_value"] == 2.83


def test_a_model_that_beats_the_baseline_exports_with_its_verdict(tmp_path):
    from imuedge.export.export_model_dir import export_model_dir

    manifest = export_model_dir(_checkpoint_dir(tmp_path, 1.8, 2.83), tmp_path / "out", (1,))
    assert manifest.deploy_gate.passes and not manifest.deploy_gate.exported_anyway


def _description(kind: str, metrics: dict):
    from imuedge.train.checkpoint_description import describe_checkpoint

    return describe_checkpoint({"kind": kind, "metrics": metrics, "split": {}, "form": "stateful" if kind == "dpi_lstm" else "streaming",
                                "inputs": {"rate_hz": 100.0, "rest_calibration": False}})


def test_a_checkpoint_without_baselines_cannot_be_judged_and_is_refused(tmp_path):
    from imuedge.export.deploy_gate import deploy_gate

    with pytest.raises(ModelError, match="records no baseline"):
        deploy_gate(_description("ugdn", {"test": {"aoe_deg": 1.0}}), allow_worse=False)


def test_dpi_is_judged_on_position_rmse_against_bias_ins():
    from imuedge.export.deploy_gate import deploy_gate

    metrics = {"test": {"position": {"rmse": 10.3}},
               "test_all_methods": {"bias_ins": {"position": {"rmse": 2.5}}, "dpi_lstm": {"position": {"rmse": 10.3}}}}
    with pytest.raises(ModelError, match="position_rmse_m 10.3 is worse than bias_ins 2.5"):
        deploy_gate(_description("dpi_lstm", metrics), allow_worse=False)


def _cv_summary(folds: int = 3, seeds: int = 2, per_run: dict | None = None, **means) -> dict:
    """A cv.json with ``folds`` × ``seeds`` runs, each row at its mean ± a fixed spread (the same for every row of a
    run, so the pairs cancel it), or at the values of ``per_run`` [row] (one per run)."""
    runs = []
    for i in range(folds * seeds):
        wobble = 0.3 * ((i % 3) - 1)
        values = {row: m + wobble for row, m in means.items()}
        values.update({row: v[i] for row, v in (per_run or {}).items()})
        runs.append({"fold": f"{i // seeds}_f", "seed": i % seeds, "total_deg": values})
    rows = set(means) | set(per_run or {})
    summary = {row: {"mean": float(np.mean([r["total_deg"][row] for r in runs])), "std": 0.1, "runs": len(runs)}
               for row in rows}
    return {"metric": "total_deg", "model_kind": "ugdn", "folds": [{"name": f"{f}_f"} for f in range(folds)],
            "seeds": list(range(seeds)), "runs": runs, "summary": summary}


def test_the_magnetometers_pipelines_compete_and_the_manifest_names_the_sensors():
    """VQF 9D rows are candidates like the 6D ones; the choice says the sensors it needs, and a vehicle without a
    magnetometer (--no-magnetometer) gets the best pipeline without one, its gate against the 6D baselines alone."""
    from imuedge.export.pipeline_choice import choose_pipeline

    cv = _cv_summary(**{"vqf_9d": 2.6, "rest_calibrated+vqf9d": 2.9, "model+vqf9d": 3.0, "rest_calibrated+vqf": 3.9,
                        "vqf_6d": 3.9, "model+vqf": 3.8, "raw": 30.0})
    row, form, pipeline, gate = choose_pipeline(cv, "cv.json", "ugdn", None, allow_worse=False)
    assert row == "vqf_9d" and pipeline.attitude_filter == "vqf9d+bias_estimation" and form.form == "identity"
    assert pipeline.chosen_by["sensors"] == "gyro, accelerometer, magnetometer" and gate.passes
    assert pipeline.chosen_by["candidates"]["model+vqf"]["sensors"] == "gyro, accelerometer"
    row, form, pipeline, gate = choose_pipeline(cv, "cv.json", "ugdn", None, allow_worse=False, magnetometer=False)
    assert row == "model+vqf" and pipeline.chosen_by["sensors"] == "gyro, accelerometer"
    assert gate.baseline in ("rest_calibrated+vqf", "vqf_6d") and gate.baseline_value == 3.9 and gate.passes


def test_a_lead_within_the_noise_ships_the_classical_pipeline_and_says_the_margin_was_not_met():
    """The tiny-training case: model+mahony 7.646° against rest calibration → VQF 7.655° over 2 runs of 2 folds —
    the classical pipeline ships, and the gate says why."""
    from imuedge.export.pipeline_choice import choose_pipeline

    cv = _cv_summary(folds=2, seeds=1, per_run={"model+mahony": [7.0, 8.292], "rest_calibrated+vqf": [6.9, 8.41],
                                               "vqf_6d": [9.0, 9.0]})
    row, form, pipeline, gate = choose_pipeline(cv, "cv.json", "ugdn", None, allow_worse=False, magnetometer=False)
    assert row == "rest_calibrated+vqf" and form.form == "identity" and gate.passes
    assert "margin NOT met" in gate.reason and gate.margin["row"] == "model+mahony"
    assert gate.margin["folds_won"] == 1 and not gate.margin["passes"]
    with pytest.raises(ModelError, match="margin NOT met.*refusing to export model\\+mahony"):
        choose_pipeline(cv, "cv.json", "ugdn", "model", allow_worse=False, magnetometer=False)
    row, _, _, gate = choose_pipeline(cv, "cv.json", "ugdn", "model", allow_worse=True, magnetometer=False)
    assert row == "model+mahony" and not gate.passes and gate.exported_anyway


def test_a_learned_pipeline_ships_only_when_it_wins_most_folds_by_more_than_two_standard_errors():
    from imuedge.export.pipeline_choice import choose_pipeline

    steady = _cv_summary(folds=4, seeds=3, **{"model_cdiag_only+vqf": 2.7, "rest_calibrated+vqf": 3.0, "vqf_6d": 3.5})
    row, form, pipeline, gate = choose_pipeline(steady, "cv.json", "ugdn", None, allow_worse=False)
    assert row == "model_cdiag_only+vqf" and form.form == "diagonal" and gate.passes and "margin met" in gate.reason
    assert np.isclose(gate.margin["improvement_mean"], 0.3) and gate.margin["folds_won"] == 4
    # the same mean lead carried by one fold of four: not a majority
    carried = [0.0] * 3 + [1.2] * 3 + [0.0] * 6
    lopsided = _cv_summary(folds=4, seeds=3, per_run={
        "model+vqf": [3.0 - c for c in carried], "rest_calibrated+vqf": [3.0] * 12, "vqf_6d": [3.5] * 12})
    row, _, _, gate = choose_pipeline(lopsided, "cv.json", "ugdn", None, allow_worse=False)
    assert row == "rest_calibrated+vqf" and "better on 1 of 4 folds" in gate.reason


def test_eval_cv_and_export_speak_one_gate():
    """The same pairs give the same verdict and the same words, whichever command asks."""
    from imuedge.train.evaluate_trained_models import deploy_verdicts
    from imuedge.train.evaluation.pipeline_gate import gate_verdict, units_from_recordings

    results = [{"recording": f"r{i}", "attitude": {"ugdn+vqf": {"total_deg": 2.0 + 0.1 * i},
                                                   "rest_calibrated+vqf": {"total_deg": 2.5 + 0.1 * i},
                                                   "classical_calibration+vqf": {"total_deg": 1.0}}}
               for i in range(4)]
    means = {"ugdn+vqf": {"total_deg": 2.15}, "rest_calibrated+vqf": {"total_deg": 2.65},
             "classical_calibration+vqf": {"total_deg": 1.0}}
    verdicts = deploy_verdicts(results, means, ["ugdn"])
    # against the best classical row that can ship (the classical calibration fitted on the training data cannot)
    assert verdicts["ugdn+vqf"]["baseline"] == "rest_calibrated+vqf"
    per = {r["recording"]: {m: v["total_deg"] for m, v in r["attitude"].items()} for r in results}
    direct = gate_verdict("ugdn+vqf", "rest_calibrated+vqf", units_from_recordings(per, "ugdn+vqf", "rest_calibrated+vqf"),
                          unit_name="recording")
    assert verdicts["ugdn+vqf"]["reason"] == direct.reason and "margin met" in direct.reason


def test_export_refuses_a_cross_validation_trained_with_other_settings():
    from types import SimpleNamespace

    from imuedge.export.export_model_dir import _cv_settings_check
    from imuedge.train.cross_validation import settings_differences

    checkpoint = SimpleNamespace(config={"seed": 3, "out": "m", "optim": {"steps": 30, "lr": 0.01},
                                         "data": {"train": ["a"], "path": "/x"}})
    cv = {"resolved_config": {"seed": 0, "out": "cv", "optim": {"steps": 10, "lr": 0.01},
                              "data": {"train": ["a", "b"], "path": "../x"}}}
    assert settings_differences(cv["resolved_config"], checkpoint.config) == ["optim.steps: 10 against 30"]
    with pytest.raises(ModelError, match="optim.steps: 10 against 30.*--cv-settings-differ"):
        _cv_settings_check(cv, "cv.json", checkpoint, "model+vqf", settings_differ=False)
    assert _cv_settings_check(cv, "cv.json", checkpoint, "model+vqf", settings_differ=True) == ["optim.steps: 10 against 30"]
    same = {"resolved_config": {**checkpoint.config, "seed": 7, "data": {"train": ["z"], "path": "/y"}}}
    assert _cv_settings_check(same, "cv.json", checkpoint, "model+vqf", settings_differ=False) == []


def test_without_a_cv_a_checkpoint_with_per_recording_figures_is_judged_by_the_margin_gate():
    from imuedge.export.deploy_gate import deploy_gate

    def metrics(model: list[float], baseline: list[float]) -> dict:
        names = [f"r{i}" for i in range(len(model))]
        return {"test": {"aoe_deg": float(np.mean(model))},
                "test_recordings": {n: {"aoe_deg": v} for n, v in zip(names, model)},
                "test_baselines": {"rest_calibrated_or_raw": {"aoe_deg": float(np.mean(baseline))},
                                   "per_recording_values": dict(zip(names, baseline))}}

    # better on the mean, carried by one recording of three: the margin is not met
    with pytest.raises(ModelError, match="better on 1 of 3 recordings: margin NOT met"):
        deploy_gate(_description("ugdn", metrics([1.0, 3.1, 3.1], [3.0, 3.0, 3.0])), allow_worse=False)
    gate = deploy_gate(_description("ugdn", metrics([2.0, 2.1, 1.9, 2.0], [3.0, 3.0, 3.1, 2.9])), allow_worse=False)
    assert gate.passes and "margin met" in gate.reason and gate.margin["folds_won"] == 4
