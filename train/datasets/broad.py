"""Reader for the BROAD benchmark's HDF5 trials (Laidig et al., Data 6(7), 2021; CC BY 4.0).

Fields: imu_gyr (rad/s), imu_acc (m/s²), imu_mag (µT), opt_quat (w,x,y,z body→ENU, NaN where the
optical system lost track), opt_pos (m, ENU), movement (bool; errors are computed over it);
attribute sampling_rate (Hz). Time is implicit: t = k / sampling_rate.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.recording import Recording

_REQUIRED = ("imu_gyr", "imu_acc", "opt_quat", "movement")


def read_broad_trial(path: str | Path) -> Recording:
    """Load one BROAD trial; DataError names the file and field of any defect."""
    import h5py  # train extra; imported here so the other readers work without it

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        handle = h5py.File(path, "r")
    except OSError as exc:
        raise DataError(f"{path}: not a readable HDF5 file: {exc}") from None
    with handle as f:
        for name in _REQUIRED:
            if name not in f:
                raise DataError(f"{path}: required field {name!r} is missing")
        if "sampling_rate" not in f.attrs:
            raise DataError(f"{path}: attribute 'sampling_rate' is missing")
        rate_hz = _sampling_rate_hz(path, f.attrs["sampling_rate"])
        data = {name: _dataset(path, f, name) for name in f.keys()}
    n = data["imu_gyr"].shape[0] if data["imu_gyr"].ndim else 0
    quat = data["opt_quat"]
    if quat.shape != (n, 4):
        raise DataError(f"{path}: field 'opt_quat' must have shape ({n}, 4), got {quat.shape}")
    ref_valid = np.all(np.isfinite(quat), axis=1)
    movement = np.asarray(data["movement"])
    if movement.shape != (n,):
        raise DataError(f"{path}: field 'movement' must have shape ({n},), got {movement.shape}")
    pos = data.get("opt_pos")
    recording = Recording(
        name=path.stem,
        source="broad",
        rate_hz=rate_hz,
        t_s=np.arange(n) / rate_hz,
        gyr_rad_s=data["imu_gyr"],
        acc_m_s2=data["imu_acc"],
        mag_uT=data.get("imu_mag"),
        quat_ref=quat,
        pos_ref_m=pos,
        ref_valid=ref_valid,
        eval_mask=movement.astype(bool) & ref_valid,
        world_frame="ENU",
        meta={"file": path.name, "rest_at_start": True},
    )
    return recording.validate(origin=str(path))



def _sampling_rate_hz(path: Path, value) -> float:
    try:
        rate_hz = float(np.asarray(value).item())
    except (TypeError, ValueError):
        raise DataError(f"{path}: attribute 'sampling_rate' is {value!r}, expected a number in Hz") from None
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise DataError(f"{path}: attribute 'sampling_rate' is {rate_hz!r}, expected a finite number > 0 (Hz)")
    return rate_hz


def _dataset(path: Path, f, name: str) -> np.ndarray:
    """A field as float64 (``movement`` as stored); DataError for a group or a non-numeric field."""
    import h5py

    item = f[name]
    if not isinstance(item, h5py.Dataset):
        raise DataError(f"{path}: field {name!r} is a {type(item).__name__}, expected a numeric dataset")
    if item.dtype.kind not in "biuf":
        raise DataError(f"{path}: field {name!r} has dtype {item.dtype}, expected numbers")
    try:
        values = item[()]
    except OSError as exc:
        raise DataError(f"{path}: field {name!r} cannot be read ({exc}): the file is damaged") from None
    return np.asarray(values) if name == "movement" else np.asarray(values, float)
