"""Every shipped runtime config loads, names a model directory that opens, and a misspelled key is refused."""

from pathlib import Path

import pytest

from imuedge.core.errors import ConfigError
from imuedge.core.model_directory import open_model_directory
from imuedge.runtime.runtime_config import load_runtime_config

REPO = Path(__file__).resolve().parents[1]
CONFIGS = sorted((REPO / "configs").glob("runtime_*.yaml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_runtime_config_loads_and_its_model_opens(path, monkeypatch):
    monkeypatch.chdir(REPO)
    cfg = load_runtime_config(path)
    assert cfg.source.transport in ("can", "mavlink")
    directory = open_model_directory(cfg.model)
    assert directory.sample_rate_hz > 0


def test_a_misspelled_key_is_refused(tmp_path):
    bad = tmp_path / "runtime_bad.yaml"
    bad.write_text("model: x\nsource: {transport: can, cann: {}}\n")
    with pytest.raises(ConfigError, match="cann"):
        load_runtime_config(bad)


def test_j1939_config_decodes_ari_and_accs_with_its_axis_order():
    import numpy as np

    from imuedge.runtime.health import Health
    from imuedge.runtime.imu_decoders import SAMPLE, CanImuDecoder
    from imuedge.core.protocol.can_frames import CanCodec

    cfg = load_runtime_config(REPO / "configs" / "runtime_j1939_socketcan.yaml").source.can
    codec, health = CanCodec(), Health()
    decoder = CanImuDecoder(codec, 0.01, health, "j1939", cfg.j1939_gyro_axes, cfg.j1939_gyro_signs, cfg.j1939_accel_axes,
                            cfg.j1939_accel_signs)
    ari, accs = codec.encode_j1939({"roll_rate": 10.0, "pitch_rate": -20.0, "yaw_rate": 30.0},
                                   {"longitudinal_acc": 1.0, "lateral_acc": -2.0, "vertical_acc": 9.81}, source_address=0x42)
    assert decoder.on_frame(ari, 0.0) != SAMPLE and decoder.on_frame(accs, 0.0) == SAMPLE
    np.testing.assert_allclose(decoder.sample.gyr_rad_s, np.deg2rad([10.0, -20.0, 30.0]), atol=np.deg2rad(1 / 128))
    np.testing.assert_allclose(decoder.sample.acc_m_s2, [1.0, -2.0, 9.81], atol=0.01)
