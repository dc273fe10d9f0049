import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # tests/synthetic.py

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("IMUEDGE_SHARED_DATA", REPO.parent / "shared" / "data"))


def _dataset(name: str) -> Path:
    folder = SHARED_DATA / name
    if not folder.is_dir():
        pytest.skip(f"{folder} is absent: the real {name} recordings are not on this machine "
                    f"(set IMUEDGE_SHARED_DATA to the folder holding broad/ and tumvi/)")
    return folder


@pytest.fixture
def broad_dir() -> Path:
    return _dataset("broad")


@pytest.fixture
def tumvi_dir() -> Path:
    return _dataset("tumvi")


@pytest.fixture(scope="session")
def tiny_auv_dir(tmp_path_factory) -> Path:
    """Three 1.5-minute simulated AUV recordings (2 train, 1 test) with DVL and FOG reference."""
    from imuedge.firmware_sim.generate import generate_dataset

    out = tmp_path_factory.mktemp("tiny_auv")
    generate_dataset("auv", 3, 1.5, 7, out, 1, None)
    return out


@pytest.fixture(scope="session")
def tiny_uav_dir(tmp_path_factory) -> Path:
    """Three 40-second simulated quadrotor recordings at 500 Hz (2 train, 1 test)."""
    from imuedge.firmware_sim.generate import generate_dataset

    out = tmp_path_factory.mktemp("tiny_uav")
    generate_dataset("uav", 3, 40 / 60, 8, out, 1, None)
    return out


@pytest.fixture(scope="session")
def miscalibrated_gyro_dir(tmp_path_factory) -> Path:
    """Three 60-s recordings whose gyro reads 5 % high on every axis with 1° of misalignment —
    an error a calibration matrix can learn — plus split.json (2 train, 1 test)."""
    import json

    import numpy as np
    from synthetic import rotating_recording

    from imuedge.core.recording_file import write_recording

    out = tmp_path_factory.mktemp("miscalibrated")
    error = 1.05 * np.eye(3) + np.deg2rad(1.0) * np.array([[0, 1, 0], [-1, 0, 1], [0, -1, 0]])
    names = []
    for i in range(3):
        r = rotating_recording(rate_hz=100.0, duration_s=60.0, rest_s=3.0, seed=10 + i, name=f"mis_{i}")
        r.gyr_rad_s = r.gyr_rad_s @ error.T
        write_recording(r, out / f"{r.name}.imurec.npz")
        names.append(r.name)
    (out / "split.json").write_text(json.dumps({"train": names[:2], "test": names[2:]}))
    return out


@pytest.fixture(scope="session")
def native_library(tmp_path_factory, request):
    """The compiled sample paths as ``imuedge build-native`` builds them, in a folder of the test session's (found
    through the variable a user can set too)."""
    from imuedge.runtime.native.library import NativeBuildError, build_library, load_library

    out = tmp_path_factory.mktemp("native") / "libimuedge_sample_path.so"
    try:
        build_library(out)
    except NativeBuildError as exc:
        pytest.skip(f"no C compiler to build the compiled path: {exc}")
    patch = pytest.MonkeyPatch()
    patch.setenv("IMUEDGE_SAMPLE_PATH_LIB", str(out))
    request.addfinalizer(patch.undo)
    library, where = load_library()
    assert library is not None and where == str(out), where
    return out
