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
    directory = open_model_directory(cfg.model)
    assert directory.sample_rate_hz > 0


@pytest.mark.parametrize("section, key, value, allowed", [
    ("source", "transport", "serial", "['can', 'mavlink']"),
    ("source.can", "protocol", "j1393", "['imuedge', 'j1939']"),
    ("estimator", "rest_calibration", "maybe", "['model', 'on', 'off']"),
    ("estimator", "precision", "int4", "['auto', 'float', 'int8']"),
])
def test_an_enumerated_value_outside_its_choices_is_refused_naming_key_value_and_choices(tmp_path, section, key, value, allowed):
    path = REPO / "configs" / "runtime_auv_slcan.yaml"
    with pytest.raises(ConfigError) as raised:
        load_runtime_config(path, [f"{section}.{key}={value}"])
    message = str(raised.value)
    assert f"{section}.{key}" in message and repr(value) in message and allowed in message


def test_unquoted_yaml_on_and_off_mean_on_and_off():
    path = REPO / "configs" / "runtime_auv_slcan.yaml"
    assert load_runtime_config(path, ["estimator.rest_calibration=on"]).estimator.rest_calibration == "on"
    assert load_runtime_config(path, ["estimator.rest_calibration=off"]).estimator.rest_calibration == "off"


@pytest.mark.parametrize("override, names", [
    ("source.can.j1939_gyro_axes=[roll_rate, pitch_rate, yaw_rat]", "j1939_gyro_axes"),
    ("source.can.j1939_accel_axes=[lateral_acc, vertical_acc]", "j1939_accel_axes"),
    ("source.can.j1939_gyro_signs=[1, 1, 2]", "j1939_gyro_signs"),
    ("source.can.interface=sockcan", "interface"),
    ("estimator.initial_position_m=[0, 0]", "initial_position_m"),
    ("estimator.initial_quat_wxyz=[0, 0, 0, 0]", "initial_quat_wxyz"),
    ("estimator.initial_quat_wxyz=[.nan, 0, 0, 1]", "initial_quat_wxyz"),
    ("estimator.deadline_s=0", "deadline_s"),
    ("stale_after_s=0", "stale_after_s: 0.0, expected a finite number from 0.001 to 3600"),  # would spin a core on recv(0)
    ("estimator.deadline_s=1e-12", "deadline_s: 1e-12, expected a finite number from 0.0001 to 10"),  # every step falls back
    ("estimator.deadline_s=1e300", "deadline_s: 1e\\+300"),
    ("estimator.max_fill_frames=-1", "max_fill_frames: -1, expected a count ≥ 0"),
    ("outputs.health_rate_hz=1e9", "health_rate_hz: 1000000000.0, expected a finite number from 0.01 to 1000"),
    ("outputs.health_rate_hz=1e-300", "health_rate_hz: 1e-300"),
    ("log.status_every_s=1e-9", "status_every_s: 1e-09"),
    ("source.can.bitrate=123456", "bitrate: 123456, expected one of"),
    ("source.can.options=[1, 2]", "options: expected a mapping"),
    ("source.mavlink.baud=921601", "baud: 921601, expected a serial baud rate"),
    ("outputs.health_rate_hz=-10", "health_rate_hz"),
    ("stop.max_samples=0", "max_samples: 0"),
    ("stop.idle_exit_s=-1", "idle_exit_s"),
    ("reconnect_max_s=0.01", "reconnect_max_s"),
    ("source.transport=CAN", "'CAN' is not one of the allowed values"),
    ("log.status_every_s=0", "log.status_every_s"),
])
def test_values_that_would_fail_at_the_first_frame_are_refused_at_load(override, names):
    path = REPO / "configs" / "runtime_j1939_socketcan.yaml"
    with pytest.raises(ConfigError, match=names):
        load_runtime_config(path, [override])


def test_a_misspelled_key_is_refused(tmp_path):
    bad = tmp_path / "runtime_bad.yaml"
    bad.write_text("model: x\nsource: {transport: can, cann: {}}\n")
    with pytest.raises(ConfigError, match="cann"):
        load_runtime_config(bad)


def test_j1939_config_decodes_ari_and_accs_with_its_axis_order():
    import numpy as np

    from imuedge.core.protocol.can_frames import CanCodec
    from imuedge.runtime.health import Health
    from imuedge.runtime.imu_decoders import CanImuDecoder, ImuSample

    cfg = load_runtime_config(REPO / "configs" / "runtime_j1939_socketcan.yaml").source.can
    codec, health = CanCodec(), Health()
    decoder = CanImuDecoder(codec, 0.01, health, "j1939", cfg.j1939_gyro_axes, cfg.j1939_gyro_signs, cfg.j1939_accel_axes,
                            cfg.j1939_accel_signs)
    ari, accs = codec.encode_j1939({"roll_rate": 10.0, "pitch_rate": -20.0, "yaw_rate": 30.0},
                                   {"longitudinal_acc": 1.0, "lateral_acc": -2.0, "vertical_acc": 9.81}, source_address=0x42)
    assert decoder.on_frame(ari, 0.0) is None and isinstance(decoder.on_frame(accs, 0.0), ImuSample)
    np.testing.assert_allclose(decoder.sample.gyr_rad_s, np.deg2rad([10.0, -20.0, 30.0]), atol=np.deg2rad(1 / 128))
    np.testing.assert_allclose(decoder.sample.acc_m_s2, [1.0, -2.0, 9.81], atol=0.01)


def test_only_interfaces_to_a_bus_on_this_computer_are_opened(capsys):
    """Every name on the list is a python-can interface; each python-can interface off it (those that carry
    frames over an IP network) is refused at load by the runtime and by ``sim stream``, before any bus opens."""
    import can

    from imuedge.cli import main
    from imuedge.core.protocol.can_interfaces import LOCAL_CAN_INTERFACES

    assert LOCAL_CAN_INTERFACES <= set(can.interfaces.VALID_INTERFACES)
    off_the_list = sorted(set(can.interfaces.VALID_INTERFACES) - LOCAL_CAN_INTERFACES)
    path = REPO / "configs" / "runtime_j1939_socketcan.yaml"
    for name in off_the_list:
        with pytest.raises(ConfigError, match=f"interface: '{name}' is not a python-can interface to a CAN bus on this computer"):
            load_runtime_config(path, [f"source.can.interface={name}"])
        assert main(["sim", "stream", "--preset", "auv", "--minutes", "0.01", "--interface", name]) == 2
        assert f"--interface: '{name}' is not a python-can interface to a CAN bus on this computer" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="'sockcan' is not a python-can interface"):
        load_runtime_config(path, ["source.can.interface=sockcan"])


def test_a_key_given_twice_is_refused_naming_both_lines(tmp_path):
    """YAML keeps the last of two equal keys silently: a second ``source:`` would drop the first one's CAN channel."""
    path = tmp_path / "twice.yaml"
    text = (REPO / "configs" / "runtime_auv_slcan.yaml").read_text()
    path.write_text(text + "source:\n  transport: mavlink\n")
    first = 1 + next(i for i, line in enumerate(text.splitlines()) if line.startswith("source:"))
    last = len(text.splitlines()) + 1
    with pytest.raises(ConfigError, match=f"key 'source' given twice \\(lines {first} and {last}\\)"):
        load_runtime_config(path)


def test_a_config_that_is_not_utf8_and_a_set_value_that_is_not_yaml_are_one_error_each(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes((REPO / "configs" / "runtime_auv_slcan.yaml").read_bytes() + "# caf\xe9\n".encode("latin-1"))
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        load_runtime_config(path)
    with pytest.raises(ConfigError, match=r"override 'stop.idle_exit_s=\[1': the value is not valid YAML"):
        load_runtime_config(REPO / "configs" / "runtime_auv_slcan.yaml", ["stop.idle_exit_s=[1"])


def test_the_mavlink_imu_id_cannot_be_the_corrected_rates_id():
    with pytest.raises(ConfigError, match="imu_id: 1, expected 0–255 and not 1"):
        load_runtime_config(REPO / "configs" / "runtime_uav_mavlink.yaml", ["source.mavlink.imu_id=1"])


@pytest.mark.parametrize("overrides, message", [
    (["log.can_log=out/x.blf", "log.status=out/x.blf"], "status: 'out/x.blf' is the same file as can_log"),
    (["log.recording=out/r.imurec.npz", "log.mcap=out/r.imurec.npz"], "mcap: 'out/r.imurec.npz' is the same file as recording"),
    (["log.recording=out/r.imurec.npz", "log.status=out/r.imurec.journal"],
     "recording's journal: 'out/r.imurec.journal' is the same file as status"),
])
def test_two_logs_on_one_path_are_refused_at_load(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_runtime_config(REPO / "configs" / "runtime_auv_slcan.yaml", overrides)


def test_a_log_path_naming_a_directory_and_an_slcan_tty_rate_that_is_no_rate_are_refused_at_load(tmp_path):
    config = REPO / "configs" / "runtime_auv_slcan.yaml"
    with pytest.raises(ConfigError, match="recording: .* is a directory; name the file to write"):
        load_runtime_config(config, [f"log.recording={tmp_path}"])
    with pytest.raises(ConfigError, match="options.tty_baudrate: 'abc', expected a serial baud rate"):
        load_runtime_config(config, ["source.can.interface=slcan", "source.can.options={tty_baudrate: abc}"])
