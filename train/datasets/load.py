"""Find and load every recording under a path, whatever its format.

A path may be: a BROAD folder (``NN_*.hdf5``), a TUM-VI folder (``dataset-*.csv`` + ``*_gt.csv``),
an EuRoC/ASL folder (holding ``mav0/``) or a folder of them, a folder of project recordings
(``*.imurec.npz``), PX4 logs (``.ulg``), ArduPilot DataFlash logs (``.bin``),
CSVs with a column map (``NAME.columns.yaml`` beside ``NAME.csv``),
ROS bags (ROS 1 ``.bag``; ROS 2 bag folders with ``metadata.yaml``, or one ``.mcap`` /
``.db3``), the MCAP files imuedge itself writes, or one file of any of these.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

from imuedge.core.errors import DataError
from imuedge.core.recording import Recording
from imuedge.core.recording_file import SUFFIX, read_recording
from imuedge.core.sensor_limits import SensorLimits


def _readers_for_file(path: Path) -> Callable[[Path], Recording] | None:
    if path.name.endswith(SUFFIX):
        return read_recording
    if path.suffix in (".hdf5", ".h5"):
        from imuedge.train.datasets.broad import read_broad_trial

        return read_broad_trial
    if path.suffix == ".csv" and path.with_name(path.stem + ".columns.yaml").is_file():  # a CSV with a column map
        from imuedge.train.datasets.mapped_csv import read_mapped_csv

        return read_mapped_csv
    if path.suffix == ".csv" and path.name.startswith("dataset-") and not path.stem.endswith("_gt"):
        from imuedge.train.datasets.tumvi import read_tumvi_room

        return read_tumvi_room
    if path.suffix.lower() == ".bin":
        from imuedge.train.datasets.ardupilot_dataflash import read_ardupilot_dataflash

        return read_ardupilot_dataflash
    if path.suffix == ".ulg":
        from imuedge.train.datasets.px4_ulog import read_px4_ulog

        return read_px4_ulog
    if path.suffix == ".mcap":
        from imuedge.train.datasets.imuedge_mcap import is_imuedge_mcap, read_imuedge_mcap

        if is_imuedge_mcap(path):  # written by imuedge (the runtime's log.mcap, convert): not a ROS 2 bag
            return read_imuedge_mcap
    if path.suffix in (".bag", ".mcap", ".db3"):
        from imuedge.train.datasets.rosbag import read_ros_bag

        return read_ros_bag
    return None


def _is_ros2_bag_folder(path: Path) -> bool:
    return (path / "metadata.yaml").is_file()


def find_recordings(path: str | Path) -> list[tuple[Path, Callable[[Path], Recording]]]:
    """(path, reader) for every recording under ``path``, sorted by name."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such file or folder")
    if path.is_file():
        reader = _readers_for_file(path)
        if reader is None:
            raise DataError(f"{path}: not a recognised recording (BROAD .hdf5, TUM-VI .csv, ROS .bag/.mcap/.db3, {SUFFIX})")
        return [(path, reader)]
    if _is_ros2_bag_folder(path):
        from imuedge.train.datasets.rosbag import read_ros_bag

        return [(path, read_ros_bag)]
    if (path / "mav0").is_dir():
        from imuedge.train.datasets.euroc import read_euroc_folder

        return [(path, read_euroc_folder)]
    found = [(p, r) for p in sorted(path.iterdir()) if p.is_file() and (r := _readers_for_file(p))]
    found += [entry for p in sorted(path.iterdir()) if p.is_dir() and ((p / "mav0").is_dir() or _is_ros2_bag_folder(p))
              for entry in find_recordings(p)]
    if not found:
        raise DataError(f"{path}: holds no recordings (BROAD .hdf5, TUM-VI .csv, EuRoC mav0/, ROS bags, {SUFFIX})")
    return found


def read_within_limits(file_path: Path, reader: Callable[[Path], Recording], limits: SensorLimits | None) -> Recording:
    """One recording, refused (DataError) where it goes beyond the user's sensor ``limits``."""
    recording = reader(file_path)
    return limits.check_recording(recording, str(file_path)) if limits is not None else recording


def iter_recordings(path: str | Path, limits: SensorLimits | None = None) -> Iterator[Recording]:
    """Load the recordings under ``path`` one at a time (each checked against ``limits`` where given)."""
    for file_path, reader in find_recordings(path):
        yield read_within_limits(file_path, reader, limits)
