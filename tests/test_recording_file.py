"""The project's own recording format: round trip, self-description, versioning and malformed files."""

import io
import json
import zipfile

import numpy as np
import pytest
from synthetic import rotating_recording

from imuedge.core.errors import DataError
from imuedge.core.recording_file import SCHEMA_VERSION, read_header, read_recording, write_recording


def test_round_trip_preserves_every_field(tmp_path):
    rec = rotating_recording(duration_s=5.0)
    path = write_recording(rec, tmp_path / "a")
    assert path.name == "a.imurec.npz"
    back = read_recording(path)
    for name in ("t_s", "gyr_rad_s", "acc_m_s2", "quat_ref", "pos_ref_m", "vel_ref_m_s", "ref_valid", "eval_mask"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    assert back.mag_uT is None
    np.testing.assert_array_equal(back.extras["true_gyr_rad_s"], rec.extras["true_gyr_rad_s"])
    assert (back.name, back.source, back.rate_hz, back.world_frame) == (rec.name, rec.source, rec.rate_hz, rec.world_frame)


def test_header_describes_units_and_version(tmp_path):
    path = write_recording(rotating_recording(duration_s=2.0), tmp_path / "a")
    header = read_header(path)
    assert header["format"] == "imuedge-recording" and header["schema_version"] == SCHEMA_VERSION
    assert header["fields"]["gyr_rad_s"]["unit"] == "rad/s"
    assert header["fields"]["extra__true_gyr_rad_s"]["unit"] == "rad/s"


def _rewrite(path, mutate):
    with np.load(path) as archive:
        arrays = {k: archive[k] for k in archive.files}
    mutate(arrays)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _header(arrays):
    return json.loads(arrays["header"].tobytes())


def _set_header(arrays, header):
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)


def test_newer_schema_version_is_refused(tmp_path):
    path = write_recording(rotating_recording(duration_s=2.0), tmp_path / "a")
    _rewrite(path, lambda a: _set_header(a, {**_header(a), "schema_version": SCHEMA_VERSION + 1}))
    with pytest.raises(DataError, match="schema_version"):
        read_recording(path)


def test_missing_field_is_named(tmp_path):
    path = write_recording(rotating_recording(duration_s=2.0), tmp_path / "a")

    def drop_gyro(a):
        del a["gyr_rad_s"]
        header = _header(a)
        del header["fields"]["gyr_rad_s"]
        _set_header(a, header)

    _rewrite(path, drop_gyro)
    with pytest.raises(DataError, match=r"a\.imurec\.npz.*'gyr_rad_s' is missing"):
        read_recording(path)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("gyr_rad_s", lambda g: g[:, :2], "'gyr_rad_s' must have shape"),
        ("t_s", lambda t: t[::-1].copy(), "'t_s' is not strictly increasing"),
        ("acc_m_s2", lambda a: np.where(np.arange(len(a))[:, None] == 7, np.nan, a),
         "'acc_m_s2' has NaN or Inf at 1 samples, first at sample 7"),
        ("quat_ref", lambda q: 2 * q, "'quat_ref' is not a unit quaternion"),
    ],
)
def test_malformed_arrays_are_refused_with_the_field_named(tmp_path, field, value, message):
    path = write_recording(rotating_recording(duration_s=2.0), tmp_path / "a")
    _rewrite(path, lambda a: a.__setitem__(field, value(a[field])))
    with pytest.raises(DataError, match=message):
        read_recording(path)


def test_not_an_archive_is_refused(tmp_path):
    path = tmp_path / "junk.imurec.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(DataError, match="junk.imurec.npz"):
        read_recording(path)
    with pytest.raises(DataError, match="no such recording"):
        read_recording(tmp_path / "absent.imurec.npz")


def test_archive_without_header_is_refused(tmp_path):
    buf = io.BytesIO()
    np.savez(buf, t_s=np.arange(3.0))
    path = tmp_path / "plain.imurec.npz"
    path.write_bytes(buf.getvalue())
    assert zipfile.is_zipfile(path)
    with pytest.raises(DataError, match="'header' is missing"):
        read_recording(path)


def test_a_time_base_in_the_wrong_unit_or_with_an_hour_long_gap_is_refused():
    import numpy as np
    import pytest as _pytest

    from imuedge.core.errors import DataError
    from imuedge.core.recording import Recording

    def recording(t):
        n = len(t)
        return Recording(name="r", source="test", rate_hz=200.0, t_s=t, gyr_rad_s=np.zeros((n, 3)), acc_m_s2=np.zeros((n, 3)),
                         ref_valid=np.zeros(n, bool), eval_mask=np.ones(n, bool))

    t = np.arange(2000) * 0.005
    recording(t).validate()
    with _pytest.raises(DataError, match="another unit"):
        recording(t * 1e-9).validate()  # nanoseconds read as seconds, the other way round
    gapped = t.copy()
    gapped[1000:] += 3600.0
    with _pytest.raises(DataError, match="gap of 3600.0 s after sample 999"):
        recording(gapped).validate()
