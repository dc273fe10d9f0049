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


def _cv_summary(**means) -> dict:
    return {"metric": "total_deg", "model_kind": "ugdn", "folds": [{"name": "0_a"}, {"name": "1_b"}], "seeds": [0],
            "summary": {row: {"mean": m, "std": 0.1, "runs": 2} for row, m in means.items()}}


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
