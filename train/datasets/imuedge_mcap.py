"""Reader for the MCAP files imuedge writes (``core/mcap_log``: the runtime's ``log.mcap``, ``imuedge convert …
--out X.mcap``), so what a user trimmed or kept in Foxglove comes back as a recording (``--data``, ``convert``).

Told apart from a ROS 2 bag's ``.mcap`` by the file header's library (``imuedge``). Two layouts:
- the runtime's: ``/imuedge/sample`` (every sample: what was read and what was sent) → a recording shaped as the
  runtime's own (``extras``: sample_index, rate_out_rad_s, quat_out, position_out_m, sent, fallback,
  filled_or_catch_up, latency_s), its period from the stamps (start + sample_index × period), t_s = sample_index × period;
- a dataset's: ``/imu`` and, where there is one, ``/reference/pose`` on the IMU stamps it was valid on.
Everything is read from the messages (JSON); DVL rows and the ``eval`` poses are not carried back.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.recording import Recording
from imuedge.train.datasets.magnetometer_grid import readings_on_grid
from imuedge.train.datasets.nominal_rate import nominal_rate_hz

log = logging.getLogger("imuedge.datasets")
LIBRARY = "imuedge"
_MAGIC = b"\x89MCAP0\r\n"


def is_imuedge_mcap(path: str | Path) -> bool:
    """True when the MCAP's header names imuedge as its writer (False for a ROS 2 bag, or not an MCAP at all)."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            if fh.read(len(_MAGIC)) != _MAGIC:
                return False
            fh.seek(0)
            return make_reader(fh).get_header().library == LIBRARY
    except Exception:  # noqa: BLE001 — any damage: not ours to claim; the ROS reader gives the clear error
        return False


def read_imuedge_mcap(path: str | Path) -> Recording:
    topics = _messages(Path(path))
    if "/imuedge/sample" in topics:
        return _runtime_recording(Path(path), topics["/imuedge/sample"])
    if "/imu" in topics:
        return _dataset_recording(Path(path), topics["/imu"], topics.get("/reference/pose", []), topics.get("/imu/mag"))
    raise DataError(f"{path}: an imuedge MCAP with neither /imuedge/sample nor /imu (topics: {sorted(topics) or 'none'})")


def _messages(path: Path) -> dict[str, list[tuple[int, dict]]]:
    from mcap.exceptions import McapError

    from imuedge.core.mcap_log import read_json_messages_whole_or_cut

    try:
        messages, whole = read_json_messages_whole_or_cut(path)
    except (McapError, ValueError, EOFError, OSError) as exc:
        raise DataError(f"{path}: cannot read this MCAP ({type(exc).__name__}: {exc})") from None
    if not whole and not messages:
        raise DataError(f"{path}: cannot read this MCAP: it ends mid-write before its first whole chunk (its writer "
                        "was stopped); a runtime MCAP's rows are all in the run's journal (imuedge recover)")
    if not whole:
        log.warning("%s: the MCAP ends mid-write (its writer was stopped): read up to its last whole chunk, "
                    "%d messages; the run's journal (imuedge recover) holds every row", path,
                    sum(len(m) for m in messages.values()))
    return messages


def _xyz(messages, key: str) -> np.ndarray:
    return np.array([[m[key][a] for a in "xyz"] for _, m in messages], float)


def _wxyz(orientations) -> np.ndarray:
    return np.array([[o[a] for a in "wxyz"] for o in orientations], float)


def _runtime_recording(path: Path, samples: list) -> Recording:
    index = np.array([m["sample_index"] for _, m in samples], np.int64)
    stamps = np.array([t for t, _ in samples], np.int64)
    if len(index) < 2 or np.any(np.diff(index) <= 0):
        raise DataError(f"{path}: /imuedge/sample needs ≥ 2 messages with increasing sample_index")
    period_s = float(stamps[-1] - stamps[0]) / float(index[-1] - index[0]) * 1e-9  # stamps = start + index × period
    flags = {k: np.array([m[k] for _, m in samples], bool) for k in ("sent", "fallback", "filled_or_catch_up")}
    latency_ms = np.array([m["latency_ms"] for _, m in samples], float)
    extras = {"sample_index": index.astype(float), "rate_out_rad_s": _xyz(samples, "rate_corrected"),
              "quat_out": _wxyz(m["orientation"] for _, m in samples), "position_out_m": _xyz(samples, "position"),
              "latency_s": np.where(latency_ms < 0, -1.0, latency_ms * 1e-3), **flags}
    # as the runtime's own recording: one row per sample it processed, t = sample_index × period (an outage in both)
    return Recording(name=path.stem, source="imuedge-runtime", rate_hz=1.0 / period_s, t_s=index * period_s,
                     gyr_rad_s=_xyz(samples, "gyr_in"), acc_m_s2=_xyz(samples, "acc_in"), extras=extras,
                     meta={"t0_ns": int(stamps[0]), "read_from": "imuedge MCAP (/imuedge/sample)"})


def _dataset_recording(path: Path, imu: list, poses: list, mag: list | None = None) -> Recording:
    stamps = np.array([t for t, _ in imu], np.int64)
    if len(stamps) < 2 or np.any(np.diff(stamps) <= 0):
        raise DataError(f"{path}: /imu needs ≥ 2 messages with increasing stamps")
    t_s = (stamps - stamps[0]) * 1e-9
    quat = pos = valid = None
    if poses:
        pose_stamps = np.array([t for t, _ in poses], np.int64)
        at = np.searchsorted(stamps, pose_stamps)
        on_sample = (at < len(stamps)) & (stamps[np.minimum(at, len(stamps) - 1)] == pose_stamps)
        valid = np.zeros(len(stamps), bool)
        valid[at[on_sample]] = True
        quat = np.full((len(stamps), 4), np.nan)
        pos = np.full((len(stamps), 3), np.nan)
        kept = [m["pose"] for (_, m), keep in zip(poses, on_sample) if keep]
        quat[at[on_sample]] = _wxyz(p["orientation"] for p in kept)
        pos[at[on_sample]] = np.array([[p["position"][a] for a in "xyz"] for p in kept], float)
    mag_uT = None
    if mag:  # on the IMU sample its stamp names (as written), NaN between
        mag_uT, _ = readings_on_grid(stamps, np.array([t for t, _ in mag], np.int64), _xyz(mag, "magnetic_field"))
    return Recording(name=path.stem, source="imuedge-mcap", rate_hz=nominal_rate_hz(t_s), t_s=t_s, mag_uT=mag_uT,
                     gyr_rad_s=_xyz(imu, "angular_velocity"), acc_m_s2=_xyz(imu, "linear_acceleration"), quat_ref=quat,
                     pos_ref_m=pos, ref_valid=valid, meta={"t0_ns": int(stamps[0]), "read_from": "imuedge MCAP (/imu)"})
