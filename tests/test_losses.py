"""The training losses are zero at the truth and grow with the error they are meant to see."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from synthetic import rotating_recording  # noqa: E402

from imuedge.core.rotations import quat_conjugate, quat_multiply  # noqa: E402
from imuedge.train.config_schema import DpiLossConfig  # noqa: E402
from imuedge.train.losses.dpi_loss import dpi_loss  # noqa: E402
from imuedge.train.losses.rotation_increment_loss import rotation_increment_loss  # noqa: E402


def _increment_inputs(bias_rad_s: float):
    rec = rotating_recording(rate_hz=100.0, duration_s=12.0, rest_s=0.0)
    n = 1024
    q = rec.quat_ref[: n + 1]
    ends = np.arange(0, n + 1, 16)
    dq = quat_multiply(quat_conjugate(q[ends[:-1]]), q[ends[1:]])
    gyr = torch.from_numpy(rec.gyr_rad_s[:n] + bias_rad_s).unsqueeze(0)
    dt = torch.full((1, n), 0.01, dtype=torch.float64)
    return gyr, dt, torch.from_numpy(dq).unsqueeze(0), torch.ones(1, len(dq), dtype=torch.bool)


def test_rotation_increment_loss_vanishes_for_the_true_rates():
    gyr, dt, dq, valid = _increment_inputs(0.0)
    assert float(rotation_increment_loss(gyr, dt, dq, valid, [16, 32], 0.005)) < 1e-20


def test_rotation_increment_loss_grows_with_a_gyro_bias():
    losses = [float(rotation_increment_loss(*_increment_inputs(b), [16, 32], 0.005)) for b in (1e-3, 1e-2, 1e-1)]
    assert 0 < losses[0] < losses[1] < losses[2]


def test_rotation_increment_loss_ignores_invalid_and_skipped_blocks():
    gyr, dt, dq, valid = _increment_inputs(0.0)
    gyr = gyr.clone()
    gyr[0, :64] += 1.0  # corrupt the first 4 blocks of 16
    assert float(rotation_increment_loss(gyr, dt, dq, valid, [16, 32], 0.005, skip_blocks=4)) < 1e-20
    valid = valid.clone()
    valid[0, :4] = False
    assert float(rotation_increment_loss(gyr, dt, dq, valid, [16], 0.005)) < 1e-20


def _dpi_targets(rows: int):
    g = torch.Generator().manual_seed(0)
    dq = torch.nn.functional.normalize(torch.randn(rows, 4, generator=g) * 0.1 + torch.tensor([1.0, 0, 0, 0]), dim=-1)
    targets = {"dq": dq, "dv": torch.randn(rows, 3, generator=g), "dp": torch.randn(rows, 3, generator=g) * 0.01,
               "dt": torch.full((rows,), 0.08), "valid": torch.ones(rows, dtype=torch.bool)}
    targets.update({"imu_dq": targets["dq"], "imu_dv": targets["dv"], "imu_dp": targets["dp"]})
    stats = {"translation_std": torch.ones(6), "rotation_std_rad": torch.full((3,), 0.1)}
    return targets, stats


def test_dpi_data_term_is_zero_at_the_truth_and_physics_terms_switch_off():
    targets, stats = _dpi_targets(32)
    translation = torch.cat([targets["dp"], targets["dv"]], dim=-1)
    _, terms = dpi_loss(translation, targets["dq"], targets["dq"], targets, stats, DpiLossConfig(physics=True))
    assert terms["data"] < 1e-10 and terms["quat"] < 1e-10 and terms["vec"] < 1e-10 and terms["acc"] < 1e-10
    assert set(terms) == {"data", "quat", "vec", "acc", "vel", "pos"}
    _, terms = dpi_loss(translation, targets["dq"], targets["dq"], targets, stats, DpiLossConfig(physics=False))
    assert set(terms) == {"data"}


def test_dpi_quaternion_norm_term_sees_an_unnormalised_output():
    targets, stats = _dpi_targets(8)
    translation = torch.cat([targets["dp"], targets["dv"]], dim=-1)
    _, terms = dpi_loss(translation, targets["dq"], 2.0 * targets["dq"], targets, stats, DpiLossConfig())
    assert terms["quat"] == pytest.approx(1.0, rel=1e-5)
