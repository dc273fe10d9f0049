"""TUM-VI room 2 written as a ROS 2 bag (rosbags' writer: sensor_msgs/Imu + the mocap as PoseStamped, header stamps
the CSV's times) and read back gives the CSV reader's recording to float precision, and ``imuedge eval`` on the bag
prints the same table as on the CSV. Needs ../shared/data/tumvi (skipped without it)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("torch")

from bag_files import imu_message, pose_message, typestore, write_bag  # noqa: E402

from imuedge.train.datasets.csv_table import read_csv_columns  # noqa: E402
from imuedge.train.datasets.rosbag import read_ros_bag  # noqa: E402
from imuedge.train.datasets.tumvi import read_tumvi_room  # noqa: E402

TUMVI = Path(__file__).resolve().parents[2] / "shared" / "data" / "tumvi"
ROOM = "dataset-room2_512_16"
pytestmark = [pytest.mark.data, pytest.mark.skipif(not (TUMVI / f"{ROOM}.csv").is_file(), reason=f"needs {TUMVI}/{ROOM}.csv")]


def _ns(seconds: np.ndarray) -> np.ndarray:
    return np.round(seconds * 1e9).astype(np.int64)


@pytest.fixture(scope="module")
def room2_bag(tmp_path_factory) -> Path:
    store = typestore()
    imu = read_csv_columns(TUMVI / f"{ROOM}.csv", ["Time"] + [f"angular_velocity.{a}" for a in "xyz"]
                           + [f"linear_acceleration.{a}" for a in "xyz"])
    gt = read_csv_columns(TUMVI / f"{ROOM}_gt.csv", ["Time"] + [f"transform.translation.{a}" for a in "xyz"]
                          + [f"transform.rotation.{a}" for a in "xyzw"])
    gyr = np.stack([imu[f"angular_velocity.{a}"] for a in "xyz"], 1)
    acc = np.stack([imu[f"linear_acceleration.{a}"] for a in "xyz"], 1)
    imu_msgs = [(int(t), imu_message(store, int(t), g, a)) for t, g, a in zip(_ns(imu["Time"]), gyr, acc)]
    pos = np.stack([gt[f"transform.translation.{a}"] for a in "xyz"], 1)
    quat = np.stack([gt[f"transform.rotation.{a}"] for a in "wxyz"], 1)
    pose_msgs = [(int(t), pose_message(store, int(t), p, q, frame="mocap")) for t, p, q in zip(_ns(gt["Time"]), pos, quat)]
    folder = tmp_path_factory.mktemp("bags") / ROOM  # named as the room: the model's test split names it
    return write_bag(folder, 2, {"/imu0": ("sensor_msgs/msg/Imu", imu_msgs), "/vrpn/pose": ("geometry_msgs/msg/PoseStamped", pose_msgs)},
                     "mcap")


def test_room2_from_a_ros2_bag_equals_the_csv_reader(room2_bag):
    from_bag, from_csv = read_ros_bag(room2_bag), read_tumvi_room(TUMVI / f"{ROOM}.csv")
    assert from_bag.n_samples == from_csv.n_samples and from_bag.rate_hz == from_csv.rate_hz == 200.0
    np.testing.assert_allclose(from_bag.t_s, from_csv.t_s, atol=1e-6)  # the CSV's float epoch seconds carry ~0.2 µs
    np.testing.assert_array_equal(from_bag.gyr_rad_s, from_csv.gyr_rad_s)
    np.testing.assert_array_equal(from_bag.acc_m_s2, from_csv.acc_m_s2)
    np.testing.assert_array_equal(from_bag.ref_valid, from_csv.ref_valid)
    valid = from_csv.ref_valid
    np.testing.assert_allclose(from_bag.quat_ref[valid], from_csv.quat_ref[valid], atol=1e-6)
    np.testing.assert_allclose(from_bag.pos_ref_m[valid], from_csv.pos_ref_m[valid], atol=1e-6)


@pytest.mark.slow
def test_eval_on_the_bag_prints_the_csv_table(room2_bag):
    from imuedge.train.evaluate_trained_models import evaluate_models

    model = Path(__file__).resolve().parents[1] / "models" / "ugdn_tumvi"
    reports = [evaluate_models([str(model)], str(data)) for data in (room2_bag, TUMVI / f"{ROOM}.csv")]  # what eval prints
    assert reports[0]["text"] == reports[1]["text"] and "ugdn_ccal_only+vqf" in reports[0]["text"]  # digit for digit
    tables = [json.loads(json.dumps(r["data"], allow_nan=True)) for r in reports]  # what eval --json prints
    assert tables[0].keys() == tables[1].keys()
    _assert_same_numbers(*tables)


def _assert_same_numbers(a, b, path="") -> None:
    """Every number equal to 1e-4 relative; names and text ignored. Not exactly equal: the bag carries integer-ns
    stamps, the CSV float epoch seconds (≤ 0.2 µs apart), and the filters integrate those steps (≤ 1.2e-5 seen)."""
    if isinstance(a, dict):
        for key in a.keys() & b.keys():
            if key not in ("data", "file", "source", "meta"):
                _assert_same_numbers(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, list) and a and not isinstance(a[0], str):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_numbers(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and path.endswith((".improvement_mean", ".improvement_standard_error")):
        # the gate's differences of two rows compared above at 1e-4: their 1e-4 becomes ~1e-4 absolute here
        assert a == pytest.approx(b, abs=2e-4), path
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-4, abs=1e-9), path
