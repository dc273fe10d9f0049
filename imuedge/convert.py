"""``imuedge convert``: any recording the readers know (BROAD, TUM-VI, EuRoC, ROS 1/2 bags, PX4, ArduPilot, mapped
CSVs, project files, the runtime's own recording) → the project's ``.imurec.npz`` or MCAP (``core/mcap_log``) for
Foxglove / PlotJuggler; a CAN log (the runtime's ``log.can_log``: .blf, .asc, .log, .trc) → MCAP, raw and decoded.

One input recording → ``--out FILE``; a folder of several → ``--out FOLDER``, one file per recording, named as
the recording with the format's suffix."""

from __future__ import annotations

from functools import partial
from pathlib import Path

from imuedge.core.errors import DataError
from imuedge.core.mcap_log import write_can_log_mcap, write_recording_mcap
from imuedge.core.recording_file import SUFFIX, write_recording
from imuedge.core.sensor_limits import SensorLimits

FORMATS = {"imurec": SUFFIX, "mcap": ".mcap"}
CAN_LOG_SUFFIXES = (".blf", ".asc", ".trc")  # python-can's log formats that are not also recordings here


def output_format(out: Path, to: str | None) -> str:
    if to:
        return to
    for name, suffix in FORMATS.items():
        if out.name.endswith(suffix):
            return name
    raise DataError(f"{out}: say --to {' or '.join(FORMATS)} (the name ends in neither {' nor '.join(FORMATS.values())})")


def _write(recording, out: Path, fmt: str) -> Path:
    return write_recording_mcap(recording, out) if fmt == "mcap" else write_recording(recording, out)


TOPIC_KEYS = (("imu_topic", "IMU"), ("reference_topic", "reference"), ("mag_topic", "magnetometer"),
              ("dvl_topic", "DVL"))


def describe(recording) -> str:
    """What a user checks before trusting a conversion: the topics chosen, rate, length, how much has a reference."""
    import numpy as np

    parts = [f"{recording.n_samples:,} samples at {recording.rate_hz:.6g} Hz over {recording.duration_s:.1f} s"]
    topics = [f"{label} {recording.meta[key]}" for key, label in TOPIC_KEYS if recording.meta.get(key)]
    if topics:
        parts.insert(0, "topics: " + ", ".join(topics))
    if recording.quat_ref is None or not recording.ref_valid.any():
        parts.append("no reference")
    else:
        parts.append(f"reference on {100.0 * recording.ref_valid.mean():.1f} % of samples, evaluated on "
                     f"{100.0 * (recording.eval_mask & recording.ref_valid).mean():.1f} %")
    if recording.mag_uT is not None:
        parts.append(f"magnetometer readings on {int(np.isfinite(recording.mag_uT).all(axis=1).sum()):,} samples")
    return "; ".join(parts)


def convert(source: str | Path, out: str | Path, to: str | None = None, bag_topics=None,
            limits: SensorLimits | None = None) -> list[tuple[str, Path, str]]:
    """Converts every recording under ``source`` (each refused where beyond the sensor ``limits``); returns
    (recording name, written path, what was read in words) for each."""
    if Path(source).suffix.lower() in CAN_LOG_SUFFIXES:
        if output_format(Path(out), to) != "mcap":
            raise DataError(f"{source}: a CAN log converts to MCAP only (--out FILE.mcap)")
        return [(Path(source).stem, write_can_log_mcap(source, out), "a CAN log: raw and decoded frames")]
    from imuedge.train.datasets.load import find_recordings, read_within_limits
    from imuedge.train.datasets.rosbag import read_ros_bag

    found = find_recordings(source)
    out = Path(out)
    into_folder = out.is_dir() or len(found) > 1
    if into_folder and out.exists() and not out.is_dir():
        raise DataError(f"{source} holds {len(found)} recordings: --out must be a folder (got the file {out})")
    written = []
    for path, reader in found:
        if reader is read_ros_bag and bag_topics is not None:
            reader = partial(read_ros_bag, topics=bag_topics)
        recording = read_within_limits(path, reader, limits)
        if into_folder:
            fmt = to or "imurec"
            target = out / f"{recording.name}{FORMATS[fmt]}"
        else:
            fmt, target = output_format(out, to), out
        written.append((recording.name, _write(recording, target, fmt), describe(recording)))
    return written
