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
