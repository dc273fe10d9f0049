"""The wire protocols as specified: resolution finer than sensor noise, enough range, a counter that
pairs the halves, J1939 identifiers, MAVLink frame conventions."""

import numpy as np
import pytest

from imuedge.core.protocol.can_frames import ACCEL, GYRO, OUTPUT, CanCodec, j1939_pgn
from imuedge.core.protocol.mavlink_frames import attitude_ned_frd, enu_to_ned, frd_to_flu


@pytest.fixture(scope="module")
def codec():
    return CanCodec()


def test_imu_frames_resolve_finer_than_noise_over_the_required_range(codec):
    gyro = codec.gyro.get_signal_by_name("gyr_x")
    accel = codec.accel.get_signal_by_name("acc_x")
    assert np.rad2deg(gyro.scale) <= 0.01 and codec.gyro_limit_rad_s >= np.deg2rad(2000)
    assert accel.scale <= 9.80665e-3 and codec.accel_limit_m_s2 >= 16 * 9.80665
    assert codec.gyro.length == codec.accel.length == 8


def test_round_trip_within_half_a_step_and_counter_pairs_the_halves(codec):
    rng = np.random.default_rng(0)
    for k in range(200):
        gyr, acc = rng.uniform(-30, 30, 3), rng.uniform(-150, 150, 3)
        g, a = codec.encode_imu(k, gyr, acc, 0.002 * k)
        sg, sa = codec.decode(GYRO, g), codec.decode(ACCEL, a)
        assert sg["counter"] == sa["counter"] == k % 16
        np.testing.assert_allclose([sg["gyr_x"], sg["gyr_y"], sg["gyr_z"]], gyr, atol=0.5e-4 + 1e-12)
        np.testing.assert_allclose([sa["acc_x"], sa["acc_y"], sa["acc_z"]], acc, atol=0.0025 + 1e-12)
        assert abs(sa["sample_time"] - (2.0 * k) % 1024) <= 0.125


def test_values_beyond_range_are_sent_at_the_limit(codec):
    g, _ = codec.encode_imu(0, [1e3, -1e3, 0], [0, 0, 0], 0.0)
    s = codec.decode(GYRO, g)
    assert s["gyr_x"] == pytest.approx(codec.gyro_limit_rad_s, abs=1e-4) and s["gyr_y"] == pytest.approx(-codec.gyro_limit_rad_s, abs=1e-4)


def test_j1939_identifiers_carry_the_inertial_pgns_from_any_source_address(codec):
    ari, accs = codec.encode_j1939({"roll_rate": 0, "pitch_rate": 0, "yaw_rate": 0},
                                   {"lateral_acc": 0, "longitudinal_acc": 0, "vertical_acc": 0}, source_address=0x33)
    assert ari.is_extended_id and j1939_pgn(ari.arbitration_id) == 61482 and ari.arbitration_id & 0xFF == 0x33
    assert j1939_pgn(accs.arbitration_id) == 61485


def test_a_frame_of_a_known_id_with_the_wrong_length_is_refused_saying_what_came(codec):
    import can

    from imuedge.core.errors import ProtocolError
    from imuedge.core.protocol.can_frames import J1939_RATE

    ari, _ = codec.encode_j1939({"roll_rate": 0, "pitch_rate": 0, "yaw_rate": 0},
                                {"lateral_acc": 0, "longitudinal_acc": 0, "vertical_acc": 0})
    short = can.Message(arbitration_id=ari.arbitration_id, data=bytes(ari.data)[:7], is_extended_id=True)
    with pytest.raises(ProtocolError, match=r"J1939_ARI \(0x.*\): DLC 7, expected 8 data bytes"):
        codec.decode(J1939_RATE, short)
    remote = can.Message(arbitration_id=ari.arbitration_id, dlc=8, is_remote_frame=True, is_extended_id=True)
    with pytest.raises(ProtocolError, match="a remote frame \\(DLC 8, no data\\), expected 8 data bytes"):
        codec.decode(J1939_RATE, remote)


def test_output_frames_are_recognised_and_decode(codec):
    frames = codec.encode_outputs(5, [0.1, -0.2, 0.3], [1.0, 0.0, 0.0, 0.0], [12.34, -5.0, 1.0])
    assert [codec.kind(f) for f in frames] == [OUTPUT] * 3
    name, signals = codec.decode_output(frames[2])
    assert name == "IMUEDGE_POSITION" and signals["pos_e"] == pytest.approx(12.34, abs=0.005)


def test_mavlink_frames_are_ned_frd():
    np.testing.assert_array_equal(frd_to_flu([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    np.testing.assert_array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    q = attitude_ned_frd([1.0, 0.0, 0.0, 0.0])  # body x (forward) pointing east = yaw +90° in NED
    yaw = np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
    assert yaw == pytest.approx(np.pi / 2)
    roll = np.arctan2(2 * (q[0] * q[1] + q[2] * q[3]), 1 - 2 * (q[1] ** 2 + q[2] ** 2))
    assert abs(roll) == pytest.approx(0.0, abs=1e-12)


def test_health_fault_codes_are_the_dbc_value_table(codec):
    """The health frame's last_fault reads the same on the bus (DBC), in the log and in Health."""
    from imuedge.runtime.health import FAULT_CODES

    table = codec.health.get_signal_by_name("last_fault").choices
    assert {str(name): int(code) for code, name in table.items() if int(code) != 0} == FAULT_CODES


def test_j1939_invalid_and_range_limits_come_from_the_dbc(codec):
    """Raw 0xFB00 and up are reserved / error / not available (J1939-71): 252 °/s and 322.56 m/s² here."""
    assert codec.j1939_rate_invalid_from_deg_s == pytest.approx(0xFB00 / 128 - 250)
    assert codec.j1939_accel_invalid_from_m_s2 == pytest.approx(0xFB00 * 0.01 - 320)
    assert (codec.pgn_ari, codec.pgn_accs) == (61482, 61485)


def test_the_per_frame_packer_equals_cantools_bit_for_bit(codec):
    """core/protocol/signal_packer.py packs and unpacks the hot-path frames with integer shifts: the bytes and
    values must be cantools' own, for every message it handles, over random in-range values."""
    from imuedge.core.protocol.signal_packer import SignalPacker

    rng = np.random.default_rng(3)
    for message in codec.db.messages:
        packer = SignalPacker(message)
        for _ in range(300):
            values = {}
            for s in message.signals:
                low, high = (s.minimum, s.maximum)
                raw = int(rng.integers(round((low - s.offset) / s.scale), round((high - s.offset) / s.scale) + 1))
                values[s.name] = raw * s.scale + s.offset + float(rng.uniform(-0.49, 0.49)) * s.scale
            ours = packer.encode([values[n] for n in packer.names])
            assert ours == message.encode(values, strict=False, scaling=True), message.name
            reference = message.decode(ours, decode_choices=False)
            decoded = packer.decode(ours)
            assert decoded.keys() == reference.keys()
            for name in reference:
                assert decoded[name] == pytest.approx(reference[name], abs=1e-12), (message.name, name)


def test_every_sensor_time_wraps_into_the_sample_time_field_the_rollover_band_included(codec):
    """Stamps in the 1023.75–1024 ms band (a replayed log's jitter lands there) and far past many rollovers: each
    encodes (never a range error) to the field's nearest value modulo 1024 ms."""
    band_ms = np.linspace(1023.70, 1024.0, 61)
    times_s = np.concatenate([band_ms, band_ms + 1024.0 * 7, [1023.8333333, 5 * 1024 - 0.1]]) / 1000.0
    for t_s in times_s:
        _, accel = codec.encode_imu(3, np.zeros(3), np.zeros(3), float(t_s))
        decoded_ms = codec.accel.decode(accel.data)["sample_time"]
        expected_ms = (round(t_s * 1000.0 / 0.25) * 0.25) % 1024.0
        assert decoded_ms == pytest.approx(expected_ms, abs=1e-9), (t_s, decoded_ms)


def test_the_magnetometer_frame_resolves_earths_field_and_travels_with_its_sample(codec):
    """IMU_MAG: 0.02 µT steps over ±2621 µT (Earth's field is 25–65 µT, a magnet beside the sensor a few mT);
    the decoder attaches it to the sample of its counter (the next one completed), and to no other."""
    from imuedge.core.protocol.can_frames import MAG
    from imuedge.runtime.health import Health
    from imuedge.runtime.imu_decoders import CanImuDecoder

    step = codec.mag.get_signal_by_name("mag_x").scale
    assert step <= 0.05 and codec.mag_range_uT[1] >= 1000 and codec.mag.length == 8
    reading = np.array([21.37, -4.11, -44.05])
    decoded = codec.decode(MAG, codec.encode_mag(19, reading))
    assert decoded["counter"] == 19 % 16
    np.testing.assert_allclose([decoded["mag_x"], decoded["mag_y"], decoded["mag_z"]], reading, atol=step / 2 + 1e-12)

    health = Health()
    decoder = CanImuDecoder(codec, 0.01, health)
    completed = []
    for k in range(4):
        frames = list(codec.encode_imu(k, np.zeros(3), [0.0, 0.0, 9.81], 0.01 * k))
        if k in (1, 3):
            frames.insert(0, codec.encode_mag(k, reading + k))
        if k == 2:
            frames.insert(0, codec.encode_mag(7, reading))  # a reading of another sample: not this one's
        for frame in frames:
            sample = decoder.on_frame(frame, 0.01 * k)
        completed.append(sample.mag_uT.copy())
    assert np.isnan(completed[0]).all() and np.isnan(completed[2]).all()
    np.testing.assert_allclose(completed[1], reading + 1, atol=step / 2 + 1e-9)
    np.testing.assert_allclose(completed[3], reading + 3, atol=step / 2 + 1e-9)
    assert health.counts["mag_frames"] == 3 and health.counts["unknown_id"] == 0


def test_highres_imu_carries_the_magnetometer_in_gauss_frd_with_its_fields_updated_bits():
    from imuedge.core.protocol.mavlink_frames import HIGHRES_IMU_MAG_FIELDS, new_mavlink, send_imu
    from imuedge.runtime.health import Health
    from imuedge.runtime.imu_decoders import MavlinkImuDecoder

    class Wire:
        def __init__(self):
            self.data = b""

        def write(self, data):
            self.data += data

    wire = Wire()
    mav = new_mavlink(wire, 1, 1)
    reading_flu = np.array([18.5, -3.25, -42.0])
    send_imu(mav, 10_000, np.zeros(3), [0.0, 0.0, 9.81], mag_flu_uT=reading_flu)
    send_imu(mav, 20_000, np.zeros(3), [0.0, 0.0, 9.81])  # no new magnetometer reading
    parser = new_mavlink(None, 2, 1)
    messages = parser.parse_buffer(wire.data)
    assert messages[0].fields_updated & HIGHRES_IMU_MAG_FIELDS == HIGHRES_IMU_MAG_FIELDS
    assert messages[0].xmag == pytest.approx(0.185) and messages[0].ymag == pytest.approx(0.0325)  # FRD, gauss
    assert messages[1].fields_updated & HIGHRES_IMU_MAG_FIELDS == 0
    health = Health()
    decoder = MavlinkImuDecoder(0.01, health)
    first = decoder.on_message(messages[0], 0.0).mag_uT.copy()
    second = decoder.on_message(messages[1], 0.01).mag_uT.copy()
    np.testing.assert_allclose(first, reading_flu, rtol=1e-6)
    assert np.isnan(second).all() and health.counts["mag_frames"] == 1


def test_a_nine_d_stage_is_refused_on_a_source_with_no_magnetometer(tmp_path):
    """J1939 has no magnetometer PGN: vqf9d there would be a silent 6D, so the run refuses to start."""
    from runtime_harness import SHIPPED_AUV_MODEL, runtime_config

    from imuedge.core.attitude_filter import AttitudeConfig
    from imuedge.core.errors import ConfigError
    from imuedge.runtime.vehicle_loop import VehicleLoop

    cfg = runtime_config(SHIPPED_AUV_MODEL, tmp_path, attitude=AttitudeConfig(filter="vqf9d"))
    cfg.source.can.protocol = "j1939"
    with pytest.raises(ConfigError, match="vqf9d.*j1939.*no magnetometer PGN"):
        VehicleLoop(cfg)
