"""Reader for ROS 1 bags (``.bag``) and ROS 2 bags (a folder with ``metadata.yaml``, or one ``.mcap`` / ``.db3``),
through ``rosbags`` (pure Python: no ROS install).

- **IMU**: a ``sensor_msgs/Imu`` topic — angular_velocity (rad/s), linear_acceleration (m/s²), in the IMU's
  frame, which REP 103 makes forward-left-up: the project's body frame as it is. Time is each message's
  ``header.stamp`` (the sensor's time, not when the bag recorder got it); stamps must strictly increase.
- **Reference** (optional): orientation and position from ``geometry_msgs/PoseStamped``,
  ``PoseWithCovarianceStamped``, ``TransformStamped`` (mocap bridges), ``nav_msgs/Odometry``, or an INS's
  ``sensor_msgs/Imu`` orientation; slerped onto the IMU times and masked where the nearest reference
  message is farther than ``max_gap_s`` (as the TUM-VI and EuRoC readers do). A reference frame named
  ``*_ned`` (REP 105) is turned to ENU/FLU in ``core/frame_conventions``; others are taken as z-up.
- **Magnetometer** (optional): ``sensor_msgs/MagneticField`` (tesla, the sensor's frame, REP 103 FLU) → µT,
  each message on the IMU sample at or after its stamp (NaN between: at its own rate).
- **DVL** (optional): body-frame velocity from ``geometry_msgs/TwistStamped`` or
  ``TwistWithCovarianceStamped``, put on the nearest IMU sample (``extras['dvl_vel_body_m_s']``,
  ``extras['dvl_valid']``, as the simulator's AUV recordings carry it).

Topics: given (``BagTopics``, or ``imuedge_topics.yaml`` beside the bag: ``imu:``, ``reference:``, ``dvl:``, ``mag:``,
and ``rate_hz:`` where the stamps do not tell the IMU's nominal rate), or chosen automatically when there is
exactly one candidate; several candidates are an error listing them.
"""

from __future__ import annotations

import sqlite3
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.frame_conventions import ned_to_enu, quat_frd_ned_to_flu_enu
from imuedge.core.recording import Recording
from imuedge.train.datasets.magnetometer_grid import readings_on_grid
from imuedge.train.datasets.nominal_rate import nominal_rate_hz
from imuedge.train.datasets.reference_interp import DEFAULT_MAX_GAP_S, interpolate_reference

IMU_TYPE = "sensor_msgs/msg/Imu"
POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
              "geometry_msgs/msg/TransformStamped", "nav_msgs/msg/Odometry")
TWIST_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/TwistWithCovarianceStamped")
MAG_TYPE = "sensor_msgs/msg/MagneticField"
UT_PER_TESLA = 1e6
TOPICS_FILE = "imuedge_topics.yaml"

ROS2_SUFFIXES = (".mcap", ".db3")


@dataclass(frozen=True)
class BagTopics:
    imu: str | None = None
    reference: str | None = None  # "" = no reference even if one is there
    dvl: str | None = None
    rate_hz: float | None = None  # the IMU's nominal rate, where nominal_rate_hz cannot tell it
    mag: str | None = None


def topics_beside(bag: Path) -> BagTopics:
    """``imuedge_topics.yaml`` in the bag's folder (or inside a ROS 2 bag folder), if there is one."""
    from imuedge.core.config import read_yaml_mapping

    for candidate in (bag / TOPICS_FILE, bag.parent / TOPICS_FILE):
        if candidate.is_file():
            values = read_yaml_mapping(candidate)
            unknown = (set(values) - {"imu", "reference", "dvl", "mag", "rate_hz"} if isinstance(values, dict)
                       else {"(not a mapping)"})
            if unknown:
                raise DataError(f"{candidate}: unknown keys {sorted(unknown)} (keys: imu, reference, dvl, mag, rate_hz)")
            rate = values.pop("rate_hz", None)
            if rate is not None and (not isinstance(rate, (int, float)) or not 1.0 <= rate <= 10_000.0):
                raise DataError(f"{candidate}: rate_hz must be a number of Hz in [1, 10000], got {rate!r}")
            return BagTopics(**{k: (str(v) if v is not None else None) for k, v in values.items()},
                             rate_hz=float(rate) if rate is not None else None)
    return BagTopics()


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _choose(bag: Path, role: str, given: str | None, topics: dict[str, str], types: tuple[str, ...], required: bool) -> str | None:
    if given == "":
        return None
    if given is not None:
        if given not in topics:
            raise DataError(f"{bag}: topic {given!r} ({role}) is not in the bag; its topics: {_listing(topics)}")
        if topics[given] not in types:
            raise DataError(f"{bag}: topic {given!r} ({role}) is {topics[given]}, not one of {list(types)}")
        return given
    candidates = sorted(t for t, kind in topics.items() if kind in types)
    if len(candidates) == 1:
        return candidates[0]
    if len(candidates) > 1:
        raise DataError(f"{bag}: several {role} topics {candidates}; choose one (--{role}-topic, or {TOPICS_FILE} beside the bag)")
    if required:
        raise DataError(f"{bag}: no {role} topic of type {list(types)}; its topics: {_listing(topics)}")
    return None


def _listing(topics: dict[str, str]) -> str:
    return ", ".join(f"{t} ({k})" for t, k in sorted(topics.items())) or "none"


def _bag_errors() -> tuple[type[BaseException], ...]:
    """What rosbags raises for a truncated, damaged or foreign file (seen: AnyReaderError for a cut .bag, .mcap
    or .db3; UnicodeDecodeError for random bytes named .bag) and for bytes that are not the declared type."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Ros1ReaderError
    from rosbags.rosbag2 import ReaderError as Ros2ReaderError
    from rosbags.serde import SerdeError

    # TypeError: rosbags' MCAP storage reading past the end of a file that is only the magic; the per-format
    # ReaderErrors: damaged record headers and sizes read while iterating messages (flipped bytes);
    # AssertionError: rosbag1's index reader asserts a damaged index record's size; OverflowError and MemoryError:
    # a damaged length field in an MCAP record asks for more bytes than exist; sqlite's errors: a damaged .db3
    errors = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, SerdeError, ValueError, OSError, EOFError, struct.error,
              IndexError, KeyError, TypeError, AssertionError, OverflowError, MemoryError, sqlite3.Error)
    try:
        import apsw  # the sqlite binding rosbags uses where it is installed

        return (*errors, apsw.Error)
    except ImportError:
        return errors


def _read_topic(reader, bag: Path, topic: str, values) -> tuple[np.ndarray, np.ndarray, str]:
    """(header stamps ns (N,), ``values(message)`` rows (N, k), the first message's frame id) in bag order: only
    numbers are kept, so an hour-long bag costs its arrays, not its message objects. A message that does not
    deserialise, or stamps that do not increase, are an error naming the message."""
    connections = [c for c in reader.connections if c.topic == topic]
    stamps, rows, frame = [], [], ""
    for index, (connection, _, raw) in enumerate(reader.messages(connections=connections)):
        try:
            message = reader.deserialize(raw, connection.msgtype)
        except _bag_errors() as exc:
            raise DataError(f"{bag}: message {index} on {topic!r} does not deserialise as {connection.msgtype}: {exc}") from None
        if not stamps:
            frame = message.header.frame_id
        stamps.append(_stamp_ns(message.header))
        rows.append(values(message))
    if not stamps:
        raise DataError(f"{bag}: topic {topic!r} has no messages")
    stamps = np.array(stamps, np.int64)
    steps = np.diff(stamps)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise DataError(f"{bag}: header stamps on {topic!r} do not increase at message {k + 1} "
                        f"({stamps[k]} ns then {stamps[k + 1]} ns)")
    return stamps, np.array(rows, float), frame


def _xyz(v) -> list[float]:
    return [v.x, v.y, v.z]


def _imu_values(message) -> list[float]:
    return [*_xyz(message.angular_velocity), *_xyz(message.linear_acceleration)]


def _pose_values(message) -> list[float]:
    """Position xyz (NaN for an INS's Imu: orientation only) and quaternion wxyz of any POSE_TYPES message."""
    if hasattr(message, "transform"):
        p, q = message.transform.translation, message.transform.rotation
    elif hasattr(message, "orientation_covariance"):
        q = message.orientation
        return [np.nan] * 3 + [q.w, q.x, q.y, q.z]
    else:
        pose = message.pose.pose if hasattr(message.pose, "pose") else message.pose
        p, q = pose.position, pose.orientation
    return [*_xyz(p), q.w, q.x, q.y, q.z]


def _twist_values(message) -> list[float]:
    twist = message.twist.twist if hasattr(message.twist, "twist") else message.twist
    return _xyz(twist.linear)


def read_ros_bag(path: str | Path, topics: BagTopics | None = None, max_gap_s: float = DEFAULT_MAX_GAP_S) -> Recording:
    """One recording from a ROS 1 or ROS 2 bag (see the module text for topics, frames and time)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = Path(path)
    topics = topics or topics_beside(bag)
    try:
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            kinds = {c.topic: c.msgtype for c in reader.connections}
            imu_topic = _choose(bag, "imu", topics.imu, kinds, (IMU_TYPE,), required=True)
            reference_types = (*POSE_TYPES, IMU_TYPE) if topics.reference else POSE_TYPES  # an INS's Imu only when named
            reference_topic = _choose(bag, "reference", topics.reference, kinds, reference_types, required=False)
            dvl_topic = _choose(bag, "dvl", topics.dvl, kinds, TWIST_TYPES, required=False)
            mag_topic = _choose(bag, "mag", topics.mag, kinds, (MAG_TYPE,), required=False)
            imu = _read_topic(reader, bag, imu_topic, _imu_values)
            reference = _read_topic(reader, bag, reference_topic, _pose_values) if reference_topic else None
            dvl = _read_topic(reader, bag, dvl_topic, _twist_values) if dvl_topic else None
            mag = _read_topic(reader, bag, mag_topic, _mag_values) if mag_topic else None
    except DataError:
        raise
    except _bag_errors() as exc:
        raise DataError(f"{bag}: not a readable ROS bag: {type(exc).__name__}: {exc}") from None
    recording = _recording(bag, topics.rate_hz, imu_topic, imu, reference_topic, reference, dvl_topic, dvl, max_gap_s)
    if mag is not None:
        stamps, values, _ = mag
        recording.mag_uT, merged = readings_on_grid(imu[0], stamps, values * UT_PER_TESLA)
        recording.meta.update(mag_topic=mag_topic, magnetometer_readings_merged=merged)
    return recording


def _mag_values(message) -> list[float]:
    return _xyz(message.magnetic_field)


def _recording(bag, rate_hz, imu_topic, imu, reference_topic, reference, dvl_topic, dvl, max_gap_s) -> Recording:
    stamps_ns, imu_rows, _ = imu
    t0_ns = int(stamps_ns[0])
    t_s = (stamps_ns - t0_ns) * 1e-9
    gyr, acc = imu_rows[:, :3], imu_rows[:, 3:]
    meta = {"file": bag.name, "imu_topic": imu_topic, "t0_ns": t0_ns, "time": "header.stamp", "rest_at_start": False,
            "body_frame": "FLU (REP 103) as the IMU publishes it"}
    fields, world = {}, "none"
    if reference is not None:
        ref_stamps, pose_rows, frame = reference
        t_ref = (ref_stamps - t0_ns) * 1e-9
        pos, quat, world = pose_rows[:, :3], pose_rows[:, 3:], frame or "unnamed"
        if world.endswith("_ned"):
            quat, pos, world = quat_frd_ned_to_flu_enu(quat), ned_to_enu(pos), f"ENU (from {world})"
        quat_i, pos_i, valid = interpolate_reference(t_ref, quat, None if np.isnan(pos).all() else pos, t_s, max_gap_s)
        fields = {"quat_ref": quat_i, "pos_ref_m": pos_i, "ref_valid": valid, "eval_mask": valid.copy()}
        meta.update(reference_topic=reference_topic, max_ref_gap_s=max_gap_s)
    extras = _dvl_on_imu_grid(stamps_ns, dvl) if dvl is not None else {}
    if dvl is not None:
        meta["dvl_topic"] = dvl_topic
    recording = Recording(name=bag.stem if bag.is_file() else bag.name, source="ros_bag",
                          rate_hz=rate_hz or nominal_rate_hz(t_s), t_s=t_s, gyr_rad_s=gyr, acc_m_s2=acc,
                          world_frame=world, meta=meta, extras=extras, **fields)
    return recording.validate(origin=str(bag))


def _dvl_on_imu_grid(imu_stamps_ns: np.ndarray, dvl: tuple[np.ndarray, np.ndarray, str]) -> dict[str, np.ndarray]:
    """Each DVL message on the IMU sample nearest its stamp (NaN and not valid elsewhere)."""
    stamps, velocities, _ = dvl
    n = len(imu_stamps_ns)
    velocity, valid = np.full((n, 3), np.nan), np.zeros(n, bool)
    after = np.clip(np.searchsorted(imu_stamps_ns, stamps), 1, n - 1)
    nearest = np.where(imu_stamps_ns[after] - stamps < stamps - imu_stamps_ns[after - 1], after, after - 1)
    inside = (stamps >= imu_stamps_ns[0]) & (stamps <= imu_stamps_ns[-1])
    velocity[nearest[inside]], valid[nearest[inside]] = velocities[inside], True
    return {"dvl_vel_body_m_s": velocity, "dvl_valid": valid}
