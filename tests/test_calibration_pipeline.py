"""The learned calibration alone as a shipped pipeline: a gyro denoiser's Ĉω with its network off (or a
calibration trained alone) exports to a model directory with the gyro models' contract — one MatMul, no state —
that verify, quantize and the vehicle runtime take as they are; ``export --cv`` ships the cross-validation's best
pipeline and names it in the manifest; the gate refuses a chosen form worse than the best classical row."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("onnx")

from runtime_harness import LoopThread, auv_recording, offline_rates, runtime_config, wired  # noqa: E402

from imuedge.core.errors import ConfigError, ModelError  # noqa: E402

SHIPPED_AUV_CHECKPOINT = "models/ugdn_sim_auv"


def _checkpoint_with_delta(tmp_path, kind="ugdn"):
    """A denoiser checkpoint whose Ĉω is far from I and whose network correction is not zero."""
    import torch

    from imuedge.train.checkpoint import save_model_dir
    from imuedge.train.models import build_model

    model = build_model(kind, {})
    with torch.no_grad():
        model.calibration_delta.copy_(torch.tensor([[0.01, 0.0, 0.02], [0.0, -0.01, 0.0], [-0.005, 0.0, 0.003]]))
        for p in model.blocks[-1].parameters():
            p.add_(0.1)
    save_model_dir(tmp_path / "m", model, {}, {
        "config": {"data": {}}, "split": {"test": ["a"]},
        "inputs": {"rate_hz": 100.0, "rest_calibration": True, "receptive_field_frames": model.receptive_field_frames},
        "metrics": {"test": {"aoe_deg": 1.0}, "test_baselines": {"rest_calibrated_or_raw": {"aoe_deg": 2.0}}}})
    return tmp_path / "m", model.calibration_matrix().detach().double().numpy()


def _cv_file(tmp_path, means: dict[str, float], kind="ugdn") -> str:
    """A cv.json of 3 folds × 1 seed whose rows sit at ``means`` give or take a spread shared by every row of a run
    (so a row 0.1° ahead of another is ahead on every fold), trained with the checkpoints' settings."""
    runs = [{"fold": f"{i}_a", "seed": 0, "total_deg": {row: v + 0.2 * (i - 1) for row, v in means.items()}}
            for i in range(3)]
    summary = {row: {"mean": v, "std": 0.2, "runs": 3, "per_fold_mean": {}} for row, v in means.items()}
    path = tmp_path / "cv.json"
    path.write_text(json.dumps({"config": "c", "model_kind": kind, "metric": "total_deg", "seeds": [0],
                                "folds": [{"name": f"{i}_a"} for i in range(3)], "runs": runs, "summary": summary,
                                "resolved_config": {"data": {}}}))
    return str(path)


def test_the_calibration_form_is_one_matmul_with_no_state_and_equals_c_omega(tmp_path):
    import onnx
    import onnxruntime

    from imuedge.export.export_model_dir import export_model_dir

    checkpoint, c = _checkpoint_with_delta(tmp_path)
    with pytest.raises(ModelError, match="--cv CV.json"):  # nothing judges the calibration alone
        export_model_dir(checkpoint, tmp_path / "refused", form="calibration")
    manifest = export_model_dir(checkpoint, tmp_path / "out", form="calibration", allow_worse=True)
    assert manifest.model_kind.value == "gyro_calibration" and manifest.state == () and manifest.receptive_field_frames == 1
    assert manifest.pipeline.name == "model_ccal_only+vqf" and manifest.deploy_gate.exported_anyway
    graph = onnx.load(str(tmp_path / "out" / "model.onnx")).graph
    assert [n.op_type for n in graph.node] == ["MatMul"]
    imu = np.random.default_rng(0).normal(size=(1, 10, 6)).astype(np.float32)
    session = onnxruntime.InferenceSession(str(tmp_path / "out" / "model.T10.onnx"))
    out = session.run(None, {"imu": imu})[0]
    np.testing.assert_allclose(out[0], imu[0, :, :3] @ c.T, atol=1e-6)


def test_verify_and_quantize_take_the_calibration_directory_as_it_is(tmp_path):
    from imuedge.core.model_directory import open_model_directory
    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.export.quantize import quantize_model_dir
    from imuedge.runtime.verify_model import verify_model

    checkpoint, _ = _checkpoint_with_delta(tmp_path)
    export_model_dir(checkpoint, tmp_path / "out", form="calibration", allow_worse=True)
    from synthetic import rotating_recording

    from imuedge.core.recording_file import write_recording

    data = tmp_path / "data"
    data.mkdir()
    write_recording(rotating_recording(rate_hz=100.0, duration_s=30.0, rest_s=3.0, seed=1, name="a"), data / "a.imurec.npz")
    added = quantize_model_dir(tmp_path / "out", data, data, calibration_frames=2000, test_frames=2000)
    for entry in added.values():  # nothing worth quantizing: the int8 twin computes what float does
        assert entry.parity_vs_float["outputs"]["gyr_corrected_rad_s"]["max_abs"] <= 1e-6
    report = verify_model(tmp_path / "out")
    assert report["passed"] and len(report["files"]) == 4, report  # float and int8, T1 and T10
    assert open_model_directory(tmp_path / "out").manifest.step_file_name("int8") == "model.int8.onnx"


def test_export_cv_ships_the_best_pipeline_and_names_it(tmp_path):
    from imuedge.core.model_directory import open_model_directory
    from imuedge.export.export_model_dir import export_model_dir

    checkpoint, c = _checkpoint_with_delta(tmp_path)
    cv = _cv_file(tmp_path, {"model+vqf": 3.0, "model_ccal_only+vqf": 1.5, "rest_calibrated+vqf": 2.5, "vqf_6d": 2.8,
                             "classical_calibration+vqf": 1.0, "model": 4.0})
    manifest = export_model_dir(checkpoint, tmp_path / "out", cv_path=cv)
    p, gate = manifest.pipeline, manifest.deploy_gate
    # the classical calibration is fitted by eval, not carried by a model directory: listed, never chosen
    assert p.name == "model_ccal_only+vqf" and p.attitude_filter == "vqf" and manifest.model_kind.value == "gyro_calibration"
    assert p.chosen_by["value"] == 1.5 and p.chosen_by["runs"] == 3
    assert not p.chosen_by["candidates"]["classical_calibration+vqf"]["shippable"]
    assert gate.passes and gate.baseline == "rest_calibrated+vqf" and gate.baseline_value == 2.5
    reread = open_model_directory(tmp_path / "out").manifest  # the manifest round-trips its pipeline
    assert reread.pipeline == p


@pytest.mark.parametrize("best, rest_calibration, attitude_filter", [
    ("rest_calibrated+vqf", True, "vqf"), ("vqf_6d", False, "vqf+bias_estimation"), ("raw", False, "integrate"),
    ("raw+vqf", False, "vqf")])
def test_where_a_classical_row_wins_the_identity_ships_with_its_input_and_filter(tmp_path, best, rest_calibration,
                                                                                attitude_filter):
    import onnxruntime

    from imuedge.export.export_model_dir import export_model_dir

    checkpoint, _ = _checkpoint_with_delta(tmp_path)
    means = {"model+vqf": 3.0, "model_ccal_only+vqf": 2.9, "rest_calibrated+vqf": 2.5, "vqf_6d": 2.8, "raw": 2.7, "raw+vqf": 2.6}
    means[best] = 1.0
    manifest = export_model_dir(checkpoint, tmp_path / "out", cv_path=_cv_file(tmp_path, means))
    assert manifest.pipeline.name == best and manifest.pipeline.attitude_filter == attitude_filter
    assert manifest.input_conventions.rest_calibration is rest_calibration
    imu = np.random.default_rng(1).normal(size=(1, 1, 6)).astype(np.float32)
    out = onnxruntime.InferenceSession(str(tmp_path / "out" / "model.onnx")).run(None, {"imu": imu})[0]
    np.testing.assert_array_equal(out[0], imu[0, :, :3])  # Ĉω = I exactly: golden vectors agree (export wrote them)


def test_a_form_worse_than_the_best_classical_row_is_refused_and_a_foreign_cv_too(tmp_path):
    from imuedge.export.export_model_dir import export_model_dir

    checkpoint, _ = _checkpoint_with_delta(tmp_path)
    cv = _cv_file(tmp_path, {"model+vqf": 3.0, "model_ccal_only+vqf": 2.9, "rest_calibrated+vqf": 2.5})
    with pytest.raises(ModelError, match="model\\+vqf 3.000 against rest_calibrated\\+vqf 2.500.*margin NOT met"):
        export_model_dir(checkpoint, tmp_path / "out", cv_path=cv, form="model")
    assert not (tmp_path / "out").exists()
    manifest = export_model_dir(checkpoint, tmp_path / "out", cv_path=cv, form="model", allow_worse=True)
    assert manifest.pipeline.name == "model+vqf" and not manifest.deploy_gate.passes and manifest.deploy_gate.exported_anyway
    foreign = _cv_file(tmp_path, {"model+vqf": 1.0, "rest_calibrated+vqf": 2.5, "vqf_6d": 2.8}, kind="gyros_net")
    with pytest.raises(ModelError, match="gyros_net models, but the checkpoint is ugdn"):
        export_model_dir(checkpoint, tmp_path / "other", cv_path=foreign)
    manifest = export_model_dir(checkpoint, tmp_path / "other", cv_path=foreign, form="identity")  # model-free rows
    assert manifest.pipeline.name == "rest_calibrated+vqf" and manifest.pipeline.chosen_by["value"] == 2.5


def test_the_runtime_runs_a_calibration_directory_and_equals_the_offline_calibration(tmp_path):
    import can

    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.firmware_sim.stream import CanSink, stream_recording

    export_model_dir(SHIPPED_AUV_CHECKPOINT, tmp_path / "cal", form="calibration", allow_worse=True)
    recording = auv_recording(20.0)
    loop = LoopThread(runtime_config(tmp_path / "cal", tmp_path, channel="cal-virtual", deadline_s=1.0)).start()
    bus = can.Bus(interface="virtual", channel="cal-virtual")
    stream_recording(recording, CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    assert summary["health"]["samples_ok"] == recording.n_samples
    out = loop.recording()
    # streamed as fast as it goes: on a loaded machine the recorder may leave whole chunks out — counted, never hidden
    assert out.n_samples == summary["samples_recorded"] == recording.n_samples - summary["recording_dropped_rows"]
    reference = offline_rates(tmp_path / "cal", wired(recording, "can"))[out.extras["sample_index"].astype(int)]
    rows = ~out.extras["fallback"]
    assert rows.mean() >= 0.99
    np.testing.assert_allclose(out.extras["rate_out_rad_s"][rows], reference[rows], atol=1e-5)


def test_a_calibration_trained_alone_learns_the_miscalibration(miscalibrated_gyro_dir, tmp_path):
    """model.kind gyro_calibration: Δ alone under the denoisers' loss recovers a 5 % scale error."""
    from imuedge.train.checkpoint import load_model
    from imuedge.train.config_schema import DataConfig, GyroModelConfig, GyroTrainConfig, OptimConfig
    from imuedge.train.gyro.training import train_gyro

    cfg = GyroTrainConfig(task="gyro", name="cal", data=DataConfig(path=str(miscalibrated_gyro_dir)),
                          model=GyroModelConfig(kind="gyro_calibration"), out=str(tmp_path / "cal"), threads=1,
                          optim=OptimConfig(steps=150, lr=3e-3, weight_decay=0.0, restart_period_steps=150, min_lr=1e-6,
                                            batch_sequences=2, sequence_frames=2048))
    payload = train_gyro(cfg, progress=False)
    model, _ = load_model(tmp_path / "cal")
    scale = np.diag(model.calibration_matrix().detach().numpy())
    assert payload["parameters"] == 9
    np.testing.assert_allclose(scale, 1 / 1.05, atol=0.01)  # C·(1.05·ω) ≈ ω


def test_the_runtime_says_when_its_attitude_filter_is_not_the_one_the_pipeline_was_chosen_with(tmp_path, caplog):
    from imuedge.core.attitude_filter import AttitudeConfig
    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.runtime.vehicle_loop import VehicleLoop

    checkpoint, _ = _checkpoint_with_delta(tmp_path)
    export_model_dir(checkpoint, tmp_path / "out", cv_path=_cv_file(tmp_path, {"model_ccal_only+vqf": 1.0, "rest_calibrated": 2.0}))
    for attitude, warned in ((AttitudeConfig(filter="integrate"), True), (AttitudeConfig(filter="vqf"), False)):
        caplog.clear()
        loop = VehicleLoop(runtime_config(tmp_path / "out", tmp_path, channel="warn-virtual", attitude=attitude))
        loop.link.close()
        assert ("ships pipeline model_ccal_only+vqf, measured with estimator.attitude.filter vqf; this config runs "
                "integrate" in caplog.text) is warned


def test_a_calibration_checkpoint_ships_its_own_calibration_or_the_identity(tmp_path):
    import torch

    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.train.checkpoint import save_model_dir
    from imuedge.train.models import build_model

    model = build_model("gyro_calibration", {})
    with torch.no_grad():
        model.calibration_delta.fill_(0.01)
    save_model_dir(tmp_path / "m", model, {}, {
        "config": {"data": {}}, "split": {"test": ["a"]},
        "inputs": {"rate_hz": 100.0, "rest_calibration": True, "receptive_field_frames": 1},
        "metrics": {"test": {"aoe_deg": 1.0}, "test_baselines": {"rest_calibrated_or_raw": {"aoe_deg": 2.0}}}})
    for best, delta in (("model+vqf", 0.01), ("rest_calibrated+vqf", 0.0)):
        means = {"model+vqf": 2.0, "rest_calibrated+vqf": 2.0, "vqf_6d": 3.0}
        means[best] = 1.0
        out = tmp_path / best
        manifest = export_model_dir(tmp_path / "m", out, cv_path=_cv_file(tmp_path, means, kind="gyro_calibration"))
        assert manifest.pipeline.name == best and manifest.model_kind.value == "gyro_calibration"
        import onnx
        from onnx import numpy_helper

        weights = numpy_helper.to_array(onnx.load(str(out / "model.onnx")).graph.initializer[0])
        np.testing.assert_allclose(weights[:3] - np.eye(3), delta, atol=1e-7)


@pytest.mark.parametrize("damage, says", [
    (lambda s: s["model+vqf"].update(mean=-5.0), "mean is -5.0"),  # a gate would pass anything against it
    (lambda s: s["rest_calibrated+vqf"].update(mean=float("nan")), "mean is nan"),
    (lambda s: s["rest_calibrated+vqf"].update(mean=float("-inf")), "mean is -inf"),
    (lambda s: s["model+vqf"].update(mean="1.0"), "mean is '1.0'"),
    (lambda s: s["model+vqf"].pop("mean") and None, "mean is None"),
    (lambda s: s.update({"vqf_6d": [1.0, 2.0]}), "a list, expected a mapping"),
    (None, "UnicodeDecodeError"),
])
def test_export_cv_refuses_a_damaged_cross_validation_in_one_line(tmp_path, capsys, damage, says):
    from imuedge.cli import main

    checkpoint, _ = _checkpoint_with_delta(tmp_path)
    cv = _cv_file(tmp_path, {"model+vqf": 1.0, "rest_calibrated+vqf": 2.5, "vqf_6d": 2.8})
    if damage is None:
        Path(cv).write_bytes(b"\xff\xfe" + bytes(range(256)))
    else:
        content = json.loads(Path(cv).read_text())
        damage(content["summary"])
        Path(cv).write_text(json.dumps(content))  # json writes NaN and -Infinity as Python reads them back
    assert main(["export", "--model", str(checkpoint), "--cv", cv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


def test_a_per_axis_scale_trained_alone_learns_the_scale_and_validates_on_every_training_recording(
        miscalibrated_gyro_dir, tmp_path, capsys):
    """model.args.diagonal: three numbers; early stopping on the held-out end of each training recording, and the
    trainer says so — and says when it kept the untrained model."""
    from imuedge.train.checkpoint import load_model
    from imuedge.train.config_schema import DataConfig, GyroModelConfig, GyroTrainConfig, OptimConfig
    from imuedge.train.gyro.training import train_gyro

    def train(steps: int, lr: float, out: str):
        cfg = GyroTrainConfig(task="gyro", name=out, data=DataConfig(path=str(miscalibrated_gyro_dir),
                                                                     validation_segment_fraction=0.25),
                              model=GyroModelConfig(kind="gyro_calibration", args={"diagonal": True}),
                              out=str(tmp_path / out), threads=1,
                              optim=OptimConfig(steps=steps, lr=lr, weight_decay=0.0, restart_period_steps=steps,
                                                min_lr=1e-6, batch_sequences=2, sequence_frames=2048,
                                                validate_every_steps=25, validation_metric="fused_total_deg"))
        return train_gyro(cfg, progress=False)

    payload = train(150, 3e-3, "scale")
    model, _ = load_model(tmp_path / "scale")
    c = model.calibration_matrix().detach().numpy()
    np.testing.assert_allclose(np.diag(c), 1 / 1.05, atol=0.01)
    assert np.count_nonzero(c - np.diag(np.diag(c))) == 0  # the off-diagonal stays exactly zero
    assert payload["validation"]["parts"] == ["mis_0 from 45 s", "mis_1 from 45 s"]
    assert payload["validation"]["best_step"] > 0 and payload["validation"]["nothing_learned"] is None
    payload = train(2, 0.5, "nothing")  # two steps far too large: step 0 wins, and the trainer says it
    assert payload["validation"]["best_step"] == 0 and "nothing was learned" in payload["validation"]["nothing_learned"]
    assert "nothing was learned" in capsys.readouterr().err


def test_the_diagonal_form_ships_the_per_axis_scale_of_a_denoisers_calibration(tmp_path):
    import onnxruntime

    from imuedge.export.export_model_dir import export_model_dir

    checkpoint, c = _checkpoint_with_delta(tmp_path)
    cv = _cv_file(tmp_path, {"model+vqf": 3.0, "model_cdiag_only+vqf": 2.0, "rest_calibrated+vqf": 2.5, "vqf_6d": 2.8})
    manifest = export_model_dir(checkpoint, tmp_path / "out", cv_path=cv)
    assert manifest.pipeline.name == "model_cdiag_only+vqf" and manifest.model_kind.value == "gyro_calibration"
    assert manifest.deploy_gate.passes and "margin met" in manifest.deploy_gate.reason
    imu = np.random.default_rng(2).normal(size=(1, 10, 6)).astype(np.float32)
    out = onnxruntime.InferenceSession(str(tmp_path / "out" / "model.T10.onnx")).run(None, {"imu": imu})[0]
    np.testing.assert_allclose(out[0], imu[0, :, :3] * np.diag(c), atol=1e-6)


def test_validation_segments_are_refused_where_nothing_uses_them():
    from imuedge.train.config_schema import DataConfig, DpiTrainConfig

    with pytest.raises(ConfigError, match="choose one"):
        DataConfig(path=".", validation=["a"], validation_segment_fraction=0.25)
    with pytest.raises(ConfigError, match="expected 0"):
        DataConfig(path=".", validation_segment_fraction=0.95)
    with pytest.raises(ConfigError, match="DPI-LSTM training has no early stopping"):
        DpiTrainConfig(task="dpi", name="x", data=DataConfig(path=".", validation_segment_fraction=0.25))
