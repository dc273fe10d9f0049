"""ROS 1 and ROS 2 bags written by rosbags' own writers (the format's library), for the reader tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _header(store, stamp_ns: int, frame: str):
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    return Header(stamp=Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)), frame_id=frame)


def imu_message(store, stamp_ns: int, gyr, acc, quat_wxyz=None, frame: str = "imu_link"):
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    q = quat_wxyz if quat_wxyz is not None else (1.0, 0.0, 0.0, 0.0)
    covariance = np.zeros(9) if quat_wxyz is not None else np.array([-1.0] + [0.0] * 8)  # -1: no orientation (REP 145)
    return store.types["sensor_msgs/msg/Imu"](
        header=_header(store, stamp_ns, frame), orientation=Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]),
        orientation_covariance=covariance, angular_velocity=Vector3(x=gyr[0], y=gyr[1], z=gyr[2]),
        angular_velocity_covariance=np.zeros(9), linear_acceleration=Vector3(x=acc[0], y=acc[1], z=acc[2]),
        linear_acceleration_covariance=np.zeros(9))


def pose_message(store, stamp_ns: int, position, quat_wxyz, frame: str = "world"):
    Pose = store.types["geometry_msgs/msg/Pose"]
    Point = store.types["geometry_msgs/msg/Point"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    q = quat_wxyz
    pose = Pose(position=Point(x=position[0], y=position[1], z=position[2]), orientation=Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]))
    return store.types["geometry_msgs/msg/PoseStamped"](header=_header(store, stamp_ns, frame), pose=pose)


def twist_message(store, stamp_ns: int, velocity, frame: str = "dvl_link"):
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    Twist = store.types["geometry_msgs/msg/Twist"]
    twist = Twist(linear=Vector3(x=velocity[0], y=velocity[1], z=velocity[2]), angular=Vector3(x=0.0, y=0.0, z=0.0))
    return store.types["geometry_msgs/msg/TwistStamped"](header=_header(store, stamp_ns, frame), twist=twist)


def mag_message(store, stamp_ns: int, field_tesla, frame: str = "mag_link"):
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    return store.types["sensor_msgs/msg/MagneticField"](
        header=_header(store, stamp_ns, frame), magnetic_field=Vector3(x=field_tesla[0], y=field_tesla[1], z=field_tesla[2]),
        magnetic_field_covariance=np.zeros(9))


def write_bag(path: Path, ros: int, topics: dict[str, tuple[str, list]], storage: str = "sqlite3") -> Path:
    """``topics``: name → (msgtype, [(receive time ns, message), …]). ROS 1: a .bag file; ROS 2: a bag folder
    (sqlite3 or mcap storage). Messages are written in receive-time order, as a recorder does."""
    store = typestore()
    rows = sorted(((t, name, msg) for name, (_, msgs) in topics.items() for t, msg in msgs), key=lambda r: r[0])
    if ros == 1:
        from rosbags.rosbag1 import Writer

        with Writer(path) as writer:
            connections = {name: writer.add_connection(name, kind, typestore=store) for name, (kind, _) in topics.items()}
            for t, name, msg in rows:
                writer.write(connections[name], t, store.serialize_ros1(msg, topics[name][0]))
        return path
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        connections = {name: writer.add_connection(name, kind, typestore=store) for name, (kind, _) in topics.items()}
        for t, name, msg in rows:
            writer.write(connections[name], t, store.serialize_cdr(msg, topics[name][0]))
    return path
