"""Every reader turns a malformed file into one clear error naming the file (and the field or row), never a
traceback: non-UTF-8 and binary CSVs, strings where numbers go, ragged and empty tables, a missing ground
truth, the wrong time unit, an hour-long gap, damaged or foreign .npz archives, HDF5 fields of the wrong kind.
Each file is made here; the command line (``imuedge baselines --data FILE``) is checked on every one."""

from pathlib import Path

import numpy as np
import pytest

from imuedge.cli import main
from imuedge.core.errors import DataError
from imuedge.train.datasets.load import iter_recordings

TUM_IMU_HEADER = ("Time," + ",".join(f"angular_velocity.{a}" for a in "xyz") + ","
                  + ",".join(f"linear_acceleration.{a}" for a in "xyz") + "\n").encode()
TUM_GT_HEADER = ("Time," + ",".join(f"transform.translation.{a}" for a in "xyz") + ","
                 + ",".join(f"transform.rotation.{a}" for a in "xyzw") + "\n").encode()


def _imu_rows(n=400, t0=1.5e9, period=0.005) -> bytes:
    return b"".join(f"{t0 + k * period:.6f},0.01,0,0,0,0,9.81\n".encode() for k in range(n))


def _gt_rows(quat="0,0,0,1") -> bytes:
    return b"".join(f"{1.5e9 + k * 0.008:.6f},0,0,0,{quat}\n".encode() for k in range(250))


def _tumvi(root: Path, imu: bytes, gt: bytes | None = TUM_GT_HEADER + _gt_rows()) -> Path:
    root.mkdir(exist_ok=True)
    (root / "dataset-room1_512_16.csv").write_bytes(imu)
    if gt is not None:
        (root / "dataset-room1_512_16_gt.csv").write_bytes(gt)
    return root / "dataset-room1_512_16.csv"


def _broad(path: Path, **changes) -> Path:
    import h5py

    fields = {"imu_gyr": np.zeros((300, 3)), "imu_acc": np.tile([0.0, 0.0, 9.81], (300, 1)),
              "opt_quat": np.tile([1.0, 0.0, 0.0, 0.0], (300, 1)), "movement": np.zeros(300)}
    rate = changes.pop("sampling_rate", 100.0)
    fields.update(changes)
    with h5py.File(path, "w") as f:
        for name, value in fields.items():
            if isinstance(value, str):  # "group": a group where a dataset belongs
                f.create_group(name)
            else:
                f[name] = value
        f.attrs["sampling_rate"] = rate
    return path


def _good_recording(path: Path) -> Path:
    from synthetic import rotating_recording

    from imuedge.core.recording_file import write_recording

    return write_recording(rotating_recording(duration_s=5.0), path)


def _damaged_member(path: Path) -> Path:
    """A valid recording with bytes of one compressed member overwritten (its CRC then fails)."""
    good = _good_recording(path)
    data = bytearray(good.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(64)
    good.write_bytes(bytes(data))
    return good


def _header_not_object(path: Path) -> Path:
    np.savez(path, header=np.frombuffer(b'["a", "list"]', dtype=np.uint8))
    return path


CASES = {
    # TUM-VI CSV
    "csv not UTF-8 in the rows": (lambda d: _tumvi(d, TUM_IMU_HEADER + b"\xff\xfe\x00x\n" + _imu_rows()), "not UTF-8 text"),
    "csv not UTF-8 in the header": (lambda d: _tumvi(d, b"\xff\xfe" + TUM_IMU_HEADER + _imu_rows()), "not UTF-8 text"),
    "csv of binary noise": (lambda d: _tumvi(d, bytes(range(256)) * 20), "not UTF-8 text"),
    "csv with a string in a number column": (lambda d: _tumvi(d, TUM_IMU_HEADER + _imu_rows() + b"abc,1,2,3,4,5,6\n"),
                                             "not a numeric CSV table"),
    "csv ragged": (lambda d: _tumvi(d, TUM_IMU_HEADER + _imu_rows() + b"1,2,3\n"), "not a numeric CSV table"),
    "csv empty": (lambda d: _tumvi(d, b""), "column 'Time' is missing"),
    "csv header only": (lambda d: _tumvi(d, TUM_IMU_HEADER), "values but the header names"),
    "csv without its ground truth": (lambda d: _tumvi(d, TUM_IMU_HEADER + _imu_rows(), gt=None), "_gt.csv: file not found"),
    "csv time in ns, not s": (lambda d: _tumvi(d, TUM_IMU_HEADER + _imu_rows(t0=1.5e18, period=5e6)),
                              "median sample period"),
    "csv with an hour-long gap": (lambda d: _tumvi(d, TUM_IMU_HEADER + _imu_rows() + _imu_rows(t0=1.5e9 + 3600)),
                                  "has a gap of"),
    "csv ground truth of zero quaternions": (lambda d: _tumvi(d, TUM_IMU_HEADER + _imu_rows(), TUM_GT_HEADER + _gt_rows("0,0,0,0")),
                                             "not a unit quaternion"),
    "csv time going backwards": (lambda d: _tumvi(d, TUM_IMU_HEADER + _imu_rows()[::-1][1:] + b"\n"),
                                 "not a numeric CSV table|not strictly increasing"),
    # the project's .imurec.npz
    "npz empty": (lambda d: _write(d / "x.imurec.npz", b""), "not an imuedge recording"),
    "npz cut short": (lambda d: _write(d / "x.imurec.npz", b"PK\x03\x04" + bytes(100)), "not an imuedge recording"),
    "npz of random bytes": (lambda d: _write(d / "x.imurec.npz", np.random.default_rng(0).bytes(5000)), "not an imuedge recording"),
    "npz of someone else's arrays": (lambda d: _savez(d / "x.imurec.npz", a=np.zeros(3)), "field 'header' is missing"),
    "npz with a header that is a JSON list": (lambda d: _header_not_object(d / "x.imurec.npz"), "not an object"),
    "npz with a damaged member": (lambda d: _damaged_member(d / "x.imurec.npz"), "damaged|not an imuedge recording"),
    # BROAD HDF5
    "hdf5 cut short": (lambda d: _write(d / "x.hdf5", b"\x89HDF\r\n\x1a\n" + bytes(64)), "not a readable HDF5 file"),
    "hdf5 strings as gyro": (lambda d: _broad(d / "x.hdf5", imu_gyr=np.array([b"a"] * 300)), "'imu_gyr' has dtype"),
    "hdf5 a group as gyro": (lambda d: _broad(d / "x.hdf5", imu_gyr="group"), "'imu_gyr' is a Group"),
    "hdf5 rate as text": (lambda d: _broad(d / "x.hdf5", sampling_rate="fast"), "'sampling_rate' is 'fast'"),
    "hdf5 rate zero": (lambda d: _broad(d / "x.hdf5", sampling_rate=0.0), "'sampling_rate' is 0.0"),
    "hdf5 gyro with two axes": (lambda d: _broad(d / "x.hdf5", imu_gyr=np.zeros((300, 2))), "must have shape"),
    "hdf5 without the reference": (lambda d: _broad_without(d / "x.hdf5", "opt_quat"), "'opt_quat' is missing"),
    # EuRoC / ASL folders
    "euroc not UTF-8": (lambda d: _write(d / "mav0" / "imu0" / "data.csv", b"\xff\xfe\x00\x01").parents[2], "not UTF-8 text"),
    "euroc without its IMU file": (lambda d: (d / "mav0").mkdir() or d, "imu0/data.csv: file not found"),
}


def _write(path: Path, data: bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def _savez(path: Path, **arrays) -> Path:
    np.savez(path, **arrays)
    return path


def _broad_without(path: Path, field: str) -> Path:
    import h5py

    _broad(path)
    with h5py.File(path, "a") as f:
        del f[field]
    return path


@pytest.fixture
def case_file(request, tmp_path):
    make, expected = CASES[request.param]
    if "hdf5" in request.param:
        pytest.importorskip("h5py")
    case = tmp_path / "case"
    case.mkdir()
    return make(case), expected


@pytest.mark.parametrize("case_file", sorted(CASES), indirect=True)
def test_a_malformed_recording_is_one_error_naming_the_file(case_file, capsys):
    import re

    path, expected = case_file
    with pytest.raises(DataError) as raised:
        list(iter_recordings(path))
    message = str(raised.value)
    assert re.search(expected, message), message
    assert str(path.parent if path.is_dir() else path).split("/case")[0] in message  # names the file
    status = main(["baselines", "--data", str(path)])
    err = capsys.readouterr().err
    assert status == 2 and "error:" in err and "Traceback" not in err, err
