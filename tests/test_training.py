"""Training runs end to end on a tiny simulated set: the loss falls, runs are deterministic, the
checkpoint carries what it must, and configs reject what they do not know."""

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from imuedge.core.errors import ConfigError  # noqa: E402
from imuedge.train.checkpoint import load_model  # noqa: E402
from imuedge.train.config_schema import (  # noqa: E402
    AugmentConfig,
    DataConfig,
    DpiModelConfig,
    DpiOptimConfig,
    DpiTrainConfig,
    GyroModelConfig,
    GyroTrainConfig,
    OptimConfig,
)
from imuedge.train.dpi.training import train_dpi  # noqa: E402
from imuedge.train.gyro.batches import GyroCropSampler, GyroTrainingSequence, step_times_s  # noqa: E402
from imuedge.train.losses.rotation_increment_loss import rotation_increment_loss  # noqa: E402
from imuedge.train.run import resolve_config  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
from imuedge.train.gyro.training import train_gyro  # noqa: E402
from imuedge.train.training_data import load_split, model_input  # noqa: E402


def _gyro_config(data_dir, out, kind="ugdn", steps=30, seed=0):
    return GyroTrainConfig(task="gyro", name="tiny", data=DataConfig(path=str(data_dir)), model=GyroModelConfig(kind=kind),
                           seed=seed, out=str(out),
                           optim=OptimConfig(steps=steps, batch_sequences=2, sequence_frames=1024, restart_period_steps=10))


def _fixed_batch_loss(model, data_dir):
    recordings, _ = load_split(DataConfig(path=str(data_dir)))
    seqs = [GyroTrainingSequence(r.name, model_input(r, True).imu, step_times_s(r.t_s), r.quat_ref, r.ref_valid)
            for r in recordings["train"]]
    imu, dt, dq, valid = GyroCropSampler(seqs, 2048, 16, AugmentConfig(), seed=123).batch(4)
    with torch.no_grad():
        return float(rotation_increment_loss(model.eval()(imu), dt, dq, valid, [16, 32], 0.005, skip_blocks=9))


@pytest.mark.parametrize("kind", ["ugdn", "gyros_net"])
def test_a_few_training_steps_lower_the_loss_on_held_fixed_crops(miscalibrated_gyro_dir, tmp_path, kind):
    from imuedge.train.models import build_model

    before = _fixed_batch_loss(build_model(kind, {}), miscalibrated_gyro_dir)
    train_gyro(_gyro_config(miscalibrated_gyro_dir, tmp_path / "m", kind), progress=False)
    model, _ = load_model(tmp_path / "m")
    after = _fixed_batch_loss(model, miscalibrated_gyro_dir)
    assert after < 0.8 * before


def test_same_seed_same_weights_and_losses(tiny_auv_dir, tmp_path):
    a = train_gyro(_gyro_config(tiny_auv_dir, tmp_path / "a", steps=4), progress=False)
    b = train_gyro(_gyro_config(tiny_auv_dir, tmp_path / "b", steps=4), progress=False)
    assert a["loss_history"] == b["loss_history"]
    ma, _ = load_model(tmp_path / "a")
    mb, _ = load_model(tmp_path / "b")
    assert all(torch.equal(x, y) for x, y in zip(ma.state_dict().values(), mb.state_dict().values()))


def test_checkpoint_stores_config_split_normalisation_commit_and_metrics(tiny_auv_dir, tmp_path):
    train_gyro(_gyro_config(tiny_auv_dir, tmp_path / "m", steps=2), progress=False)
    model, ckpt = load_model(tmp_path / "m")
    assert ckpt["config"]["model"]["kind"] == "ugdn" and ckpt["config"]["seed"] == 0
    assert ckpt["split"]["test"] == ["auv_002"] and ckpt["split"]["train"] == ["auv_000", "auv_001"]
    assert ckpt["git_commit"] and ckpt["inputs"]["rest_calibration"] is True
    assert float(model.input_std[3]) != 1.0  # normalisation was fitted and travels as a buffer
    assert np.isfinite(ckpt["metrics"]["test"]["aoe_deg"])
    summary = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert summary["metrics"]["test"]["aoe_deg"] == pytest.approx(ckpt["metrics"]["test"]["aoe_deg"])
    assert (tmp_path / "m" / "config.yaml").is_file()


@pytest.mark.parametrize("form", ["window", "stateful"])
def test_dpi_training_lowers_its_loss(tiny_uav_dir, tmp_path, form):
    cfg = DpiTrainConfig(task="dpi", name="tiny_dpi", data=DataConfig(path=str(tiny_uav_dir)), out=str(tmp_path / form),
                         model=DpiModelConfig(hidden=32, branch_hidden=16, form=form),
                         optim=DpiOptimConfig(steps=60, lr=3e-3, batch_windows=32, tbptt_frames=50))
    payload = train_dpi(cfg, progress=False)
    losses = payload["loss_history"]
    assert np.mean(losses[-10:]) < 0.7 * np.mean(losses[:5])
    assert payload["variant"] == "dpi_lstm" and payload["form"] == form
    assert np.isfinite(payload["metrics"]["test"]["position"]["rmse"])


def test_config_rejects_unknown_keys_and_applies_overrides(tmp_path):
    good = tmp_path / "c.yaml"
    good.write_text("task: gyro\nname: x\ndata: {path: somewhere}\nmodel: {kind: ugdn}\noptim: {steps: 5}\n")
    cfg = resolve_config(str(good), ["optim.lr=0.02", "model.kind=gyros_net"])
    assert cfg.optim.lr == 0.02 and cfg.model.kind == "gyros_net" and cfg.optim.steps == 5
    with pytest.raises(ConfigError, match="stpes"):
        resolve_config(str(good), ["optim.stpes=3"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("task: dpi\nname: x\ndata: {path: p}\nmodel: {dual_brnch: false}\n")
    with pytest.raises(ConfigError, match="dual_brnch"):
        resolve_config(str(bad), [])


def test_split_refuses_overlap_and_prefixes_that_match_nothing(tiny_auv_dir):
    with pytest.raises(ConfigError, match="both train and test"):
        load_split(DataConfig(path=str(tiny_auv_dir), train=["auv_00"], test=["auv_002"]))
    with pytest.raises(ConfigError, match="matches no recording"):
        load_split(DataConfig(path=str(tiny_auv_dir), train=["auv_000"], test=["room2"]))


@pytest.mark.parametrize("override, message", [
    ("loss.huber_delta_rad=0", "huber_delta_rad: 0.0, expected a finite number > 0"),  # trained a NaN model before
    ("optim.steps=0", "steps: 0"),
    ("optim.lr=-0.01", "lr: -0.01"),
    ("model.dropout=1.5", "dropout: 1.5"),
    ("optim.ema_decay=1", "ema_decay: 1"),
    ("threads=0", "threads: 0"),
    ("data.rest_window_s=0", "rest_window_s"),
    ("loss.scales_frames=[0, 16]", "scales_frames"),
    ("augment.gyro_scale_std=-0.1", "gyro_scale_std"),
])
def test_a_training_override_out_of_range_is_refused_naming_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config(str(REPO / "configs" / "ugdn_sim_auv.yaml"), [override])


def test_an_unwritable_out_is_refused_before_training_and_a_nan_loss_stops_it(tmp_path, tiny_auv_dir):
    from imuedge.core.errors import TrainingError
    from imuedge.train.run import check_output_directory

    blocked = tmp_path / "a_file"
    blocked.write_text("")
    with pytest.raises(ConfigError, match="out: cannot write to"):
        check_output_directory(str(blocked / "model"))
    cfg = _gyro_config(tiny_auv_dir, tmp_path / "m", steps=3)
    cfg.optim.lr = float("inf")
    with pytest.raises(TrainingError, match="the loss is nan"):
        train_gyro(cfg, progress=False)
    assert not (tmp_path / "m" / "checkpoint.pt").exists()


def test_the_correction_mean_penalty_is_the_rotation_a_constant_correction_integrates_to():
    """A network correction that is a constant b over a crop of T seconds pays ‖b·T‖²; Ĉω alone pays nothing."""
    import torch

    from imuedge.train.gyro.training import correction_mean_penalty_rad2
    from imuedge.train.models import build_model

    model = build_model("ugdn", {})
    imu = torch.randn(2, 100, 6)
    dt = torch.full((2, 100), 0.01, dtype=torch.float64)
    calibrated = imu[..., :3] @ model.calibration_matrix().T
    assert correction_mean_penalty_rad2(model, imu, calibrated, dt).item() == pytest.approx(0.0, abs=1e-12)
    bias = torch.tensor([1e-3, 0.0, -2e-3])
    penalty = correction_mean_penalty_rad2(model, imu, calibrated + bias, dt).item()
    assert penalty == pytest.approx(float((bias.double() * 1.0).pow(2).sum()), rel=1e-5)  # T = 100 × 10 ms
