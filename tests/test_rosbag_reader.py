"""The ROS bag reader on bags written by rosbags' own writers (ROS 1 .bag; ROS 2 sqlite3 and mcap storage):
frames, units and stamps against the values written; topic choice; malformed bags give one clear DataError."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("rosbags")

from bag_files import imu_message, mag_message, pose_message, twist_message, typestore, write_bag  # noqa: E402

from imuedge.core.errors import DataError  # noqa: E402
from imuedge.core.rotations import quat_rotate  # noqa: E402
from imuedge.train.datasets.load import find_recordings  # noqa: E402
from imuedge.train.datasets.rosbag import BagTopics, read_ros_bag  # noqa: E402

T0_NS = 1_700_000_000_123_456_789  # a Unix-epoch stamp: the reader keeps it in meta, times are relative
IMU_PERIOD_NS = 5_000_000  # 200 Hz
YAW_RATE = 0.5  # rad/s about z


def _quat_z(angle):
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def _topics(store, samples=400, imu_topic="/imu/data", pose_frame="world", extra_imu=False, stamp_order=None):
    k = np.arange(samples)
    stamps = T0_NS + k * IMU_PERIOD_NS
    if stamp_order is not None:
        stamps = stamps[stamp_order]
    gyr = np.stack([0.01 * k, -0.02 * np.ones(samples), YAW_RATE + 0.001 * k], 1)
    acc = np.stack([0.1 * np.ones(samples), 0.2 * np.ones(samples), 9.81 + 0.0001 * k], 1)
    receive = T0_NS + k * IMU_PERIOD_NS + 2_000_000  # the recorder got each message 2 ms late: the reader uses the stamp
    imu = [(int(r), imu_message(store, int(s), g, a)) for r, s, g, a in zip(receive, stamps, gyr, acc)]
    pose_stamps = T0_NS + np.arange(0, samples * IMU_PERIOD_NS, 8_333_333)  # 120 Hz mocap
    poses = [(int(s), pose_message(store, int(s), [0.001 * (s - T0_NS) * 1e-6, 2.0, -1.0], _quat_z(YAW_RATE * (s - T0_NS) * 1e-9),
                                   frame=pose_frame)) for s in pose_stamps]
    dvl_stamps = T0_NS + np.arange(1, 10) * 200_000_000 + 1_000_000  # 5 Hz, 1 ms after an IMU sample
    dvl = [(int(s), twist_message(store, int(s), [1.0, 0.1 * i, -0.05])) for i, s in enumerate(dvl_stamps)]
    topics = {imu_topic: ("sensor_msgs/msg/Imu", imu), "/mocap/pose": ("geometry_msgs/msg/PoseStamped", poses),
              "/dvl/twist": ("geometry_msgs/msg/TwistStamped", dvl)}
    if extra_imu:
        topics["/imu/raw"] = ("sensor_msgs/msg/Imu", imu)
    return topics, gyr, acc


@pytest.mark.parametrize("ros,storage,name", [(1, None, "trial.bag"), (2, "sqlite3", "trial_db3"), (2, "mcap", "trial_mcap")])
def test_reader_gives_the_values_written(ros, storage, name, tmp_path):
    store = typestore()
    topics, gyr, acc = _topics(store)
    bag = write_bag(tmp_path / name, ros, topics, storage or "sqlite3")
    recording = read_ros_bag(bag)
    assert recording.n_samples == 400 and recording.rate_hz == 200.0
    np.testing.assert_allclose(recording.t_s, np.arange(400) * 0.005, atol=1e-12)  # header stamps, not receive times
    assert recording.meta["t0_ns"] == T0_NS
    np.testing.assert_array_equal(recording.gyr_rad_s, gyr)
    np.testing.assert_array_equal(recording.acc_m_s2, acc)
    # reference slerped onto the IMU times: the yaw at each IMU time, the position's x ramp
    valid = recording.ref_valid
    assert valid[:-2].all()  # the last IMU samples lie after the last 120-Hz pose by under 10 ms
    expected_quat = np.array([_quat_z(YAW_RATE * t) for t in recording.t_s])
    np.testing.assert_allclose(recording.quat_ref[valid], expected_quat[valid], atol=1e-9)
    np.testing.assert_allclose(recording.pos_ref_m[valid, 0], recording.t_s[valid], atol=1e-9)  # x = t
    # DVL on the nearest IMU sample: 9 messages, 1 ms after samples 40, 80, …
    dvl_rows = np.flatnonzero(recording.extras["dvl_valid"])
    np.testing.assert_array_equal(dvl_rows, np.arange(1, 10) * 40)
    np.testing.assert_allclose(recording.extras["dvl_vel_body_m_s"][dvl_rows][:, 1], 0.1 * np.arange(9))
    assert recording.meta["imu_topic"] == "/imu/data" and recording.meta["reference_topic"] == "/mocap/pose"
    assert [p for p, _ in find_recordings(bag)] == [bag]  # every --data command takes the bag


def test_a_ned_reference_frame_is_turned_to_enu(tmp_path):
    store = typestore()
    topics, _, _ = _topics(store, pose_frame="map_ned")
    recording = read_ros_bag(write_bag(tmp_path / "ned.bag", 1, topics))
    valid = recording.ref_valid
    # NED position (x north, y east = 2, z down = -1) → ENU (east 2, north x, up 1)
    np.testing.assert_allclose(recording.pos_ref_m[valid][:, 0], 2.0)
    np.testing.assert_allclose(recording.pos_ref_m[valid][:, 2], 1.0)
    assert recording.world_frame == "ENU (from map_ned)"
    # the attitude rotates FLU body vectors into ENU: body forward → the direction NED's attitude gave it, in ENU
    q = recording.quat_ref[valid][50]
    yaw = YAW_RATE * recording.t_s[valid][50]  # NED yaw from north toward east
    np.testing.assert_allclose(quat_rotate(q, np.array([1.0, 0, 0])), [np.sin(yaw), np.cos(yaw), 0.0], atol=1e-9)


def test_topics_can_be_chosen_and_ambiguity_lists_the_candidates(tmp_path):
    store = typestore()
    topics, _, _ = _topics(store, extra_imu=True)
    bag = write_bag(tmp_path / "two_imus.bag", 1, topics)
    with pytest.raises(DataError, match=r"several imu topics \['/imu/data', '/imu/raw'\]"):
        read_ros_bag(bag)
    assert read_ros_bag(bag, BagTopics(imu="/imu/raw")).meta["imu_topic"] == "/imu/raw"
    (tmp_path / "imuedge_topics.yaml").write_text("imu: /imu/data\nreference: ''\n")  # no reference wanted
    recording = read_ros_bag(bag)
    assert recording.meta["imu_topic"] == "/imu/data" and recording.quat_ref is None


@pytest.mark.parametrize("case,message", [
    ("missing_topic", r"topic '/imu/none' \(imu\) is not in the bag; its topics: /dvl/twist"),
    ("wrong_type", r"topic '/mocap/pose' \(imu\) is geometry_msgs/msg/PoseStamped, not one of \['sensor_msgs/msg/Imu'\]"),
    ("truncated", r"not a readable ROS bag"),
    ("random_bytes", r"not a readable ROS bag"),
    ("non_monotonic", r"header stamps on '/imu/data' do not increase at message 101"),
    ("no_imu", r"no imu topic of type \['sensor_msgs/msg/Imu'\]"),
])
def test_malformed_bags_give_one_clear_error(case, message, tmp_path):
    store = typestore()
    order = np.r_[0:100, 100, 99, 102:400] if case == "non_monotonic" else None  # sample 100's stamp twice
    topics, _, _ = _topics(store, stamp_order=order)
    if case == "no_imu":
        del topics["/imu/data"]
    bag = write_bag(tmp_path / "bad.bag", 1, topics)
    if case == "truncated":
        data = bag.read_bytes()
        bag.write_bytes(data[: len(data) // 2])
    if case == "random_bytes":
        bag.write_bytes(np.random.default_rng(0).bytes(5000))
    given = {"missing_topic": BagTopics(imu="/imu/none"), "wrong_type": BagTopics(imu="/mocap/pose")}.get(case)
    with pytest.raises(DataError, match=message):
        read_ros_bag(bag, given)


def test_a_cut_ros2_mcap_bag_is_a_clear_error(tmp_path):
    store = typestore()
    topics, _, _ = _topics(store)
    folder = write_bag(tmp_path / "cut", 2, topics, "mcap")
    (mcap_file,) = folder.glob("*.mcap")
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: len(data) // 3])
    with pytest.raises(DataError, match="not a readable ROS bag"):
        read_ros_bag(folder)


def _bag_with_gyro_value(tmp_path, sample: int, value_rad_s: float):
    """A ROS 1 bag whose message ``sample`` carries ``value_rad_s`` on z, put into the file's bytes (as damage would)."""
    import struct

    topics, gyr, _ = _topics(typestore())
    bag = write_bag(tmp_path / "flipped.bag", 1, topics)
    data = bag.read_bytes()
    written = struct.pack("<3d", *gyr[sample])
    assert data.count(written) == 1
    bag.write_bytes(data.replace(written, struct.pack("<3d", *gyr[sample, :2], value_rad_s)))
    return bag


def test_a_bag_whose_bytes_make_a_gyro_no_imu_measures_is_refused(tmp_path):
    with pytest.raises(DataError, match=r"field 'gyr_rad_s' is beyond the sensor's full scale .* first at sample 123 \(219\)"):
        read_ros_bag(_bag_with_gyro_value(tmp_path, 123, 219.0))


def test_a_bag_beyond_the_users_sensor_is_refused_by_convert(tmp_path, capsys):
    """40 rad/s is a rate some IMUs measure, but not the 2,000 °/s part the user names: one error line, exit 2."""
    from imuedge.cli import main

    bag = _bag_with_gyro_value(tmp_path, 50, 40.0)
    assert main(["convert", str(bag), "--out", str(tmp_path / "wide.imurec.npz")]) == 0  # within any IMU's range
    assert main(["convert", str(bag), "--out", str(tmp_path / "narrow.imurec.npz"), "--gyro-limit-rad-s", "34.9"]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "(|value| > 34.9) at 1 samples, first at sample 50 (40)" in err and "Traceback" not in err
    assert not (tmp_path / "narrow.imurec.npz").exists()


@pytest.mark.parametrize("ros,storage", [(1, None), (2, "sqlite3"), (2, "mcap")])
def test_bags_with_64_flipped_bytes_are_refused_or_read_within_the_sensor(ros, storage, tmp_path):
    """Damage anywhere in the file, 40 places per storage: a clear DataError naming the bag, or a recording every
    value of which an IMU can measure — never another exception."""
    from imuedge.core.sensor_limits import WIDEST_IMU

    topics, _, _ = _topics(typestore(), samples=200)
    bag = write_bag(tmp_path / ("flipped.bag" if ros == 1 else "flipped"), ros, topics, storage or "sqlite3")
    damaged = bag if ros == 1 else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
    original = damaged.read_bytes()
    rng = np.random.default_rng(ros * 10 + len(storage or ""))
    outcomes = {"refused": 0, "read": 0}
    for _ in range(40):
        data = bytearray(original)
        start = int(rng.integers(0, len(data) - 64))
        data[start:start + 64] = bytes(b ^ 0xFF for b in data[start:start + 64])
        damaged.write_bytes(bytes(data))
        try:
            recording = read_ros_bag(bag)
        except DataError as exc:
            assert str(bag) in str(exc)
            outcomes["refused"] += 1
            continue
        outcomes["read"] += 1
        assert np.all(np.isfinite(recording.gyr_rad_s)) and np.abs(recording.gyr_rad_s).max() <= WIDEST_IMU.gyro_rad_s
        assert np.all(np.isfinite(recording.acc_m_s2)) and np.abs(recording.acc_m_s2).max() <= WIDEST_IMU.accel_m_s2
    assert outcomes["refused"] > 0


@pytest.mark.parametrize("ros,storage,name", [(1, None, "mag.bag"), (2, "mcap", "mag_mcap")])
def test_a_magnetic_field_topic_comes_in_microtesla_at_its_own_rate(ros, storage, name, tmp_path):
    """sensor_msgs/MagneticField (tesla) at 50 Hz under the 200 Hz IMU: µT on the IMU sample at or after each
    stamp, NaN between; found as the only candidate, its topic in the meta."""
    store = typestore()
    topics, _, _ = _topics(store)
    stamps = T0_NS + np.arange(100) * 20_000_000 + 1_000_000  # 50 Hz, 1 ms after an IMU sample
    field = [(int(s), mag_message(store, int(s), [21e-6 + 1e-9 * i, -3e-6, -42e-6])) for i, s in enumerate(stamps)]
    topics["/imu/mag"] = ("sensor_msgs/msg/MagneticField", field)
    recording = read_ros_bag(write_bag(tmp_path / name, ros, topics, storage or "sqlite3"))
    rows = np.flatnonzero(np.isfinite(recording.mag_uT).all(axis=1))
    np.testing.assert_array_equal(rows, np.arange(100) * 4 + 1)
    np.testing.assert_allclose(recording.mag_uT[rows[3]], [21.003, -3.0, -42.0], rtol=1e-9)
    assert recording.meta["mag_topic"] == "/imu/mag" and recording.meta["magnetometer_readings_merged"] == 0


def test_convert_says_the_topics_it_chose_the_rate_the_length_and_the_reference(tmp_path, capsys):
    from imuedge.cli import main

    topics, _, _ = _topics(typestore())
    bag = write_bag(tmp_path / "trial.bag", 1, topics)
    assert main(["convert", str(bag), "--out", str(tmp_path / "trial.imurec.npz")]) == 0
    said = capsys.readouterr().out
    assert "topics: IMU /imu/data, reference /mocap/pose, DVL /dvl/twist" in said
    assert re.search(r"400 samples at \d+(\.\d+)? Hz over \d+\.\d s; reference on \d+\.\d % of samples", said), said
