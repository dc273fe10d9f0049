"""Every external reader on a small file the test writes (good and malformed), plus the real data when present."""

import h5py
import numpy as np
import pytest
from synthetic import rotating_recording

from imuedge.core.errors import DataError
from imuedge.core.recording_file import write_recording
from imuedge.train.datasets.broad import read_broad_trial
from imuedge.train.datasets.euroc import read_euroc_folder
from imuedge.train.datasets.load import find_recordings, iter_recordings
from imuedge.train.datasets.tumvi import read_tumvi_room

# ---- BROAD ----------------------------------------------------------------------------------

def write_broad(path, rec, drop=None, override=None):
    fields = {
        "imu_gyr": rec.gyr_rad_s, "imu_acc": rec.acc_m_s2, "imu_mag": np.ones((rec.n_samples, 3)),
        "opt_quat": rec.quat_ref, "opt_pos": rec.pos_ref_m, "movement": rec.t_s > 3.0,
    }
    fields.update(override or {})
    with h5py.File(path, "w") as f:
        for name, value in fields.items():
            if name != drop:
                f[name] = value
        f.attrs["sampling_rate"] = rec.rate_hz
    return path


def test_broad_reader_on_a_good_file(tmp_path):
    rec = rotating_recording(rate_hz=2000 / 7)
    rec.quat_ref[:50] = np.nan  # optical tracking lost at the start
    got = read_broad_trial(write_broad(tmp_path / "01_test.hdf5", rec))
    assert got.source == "broad" and got.rate_hz == pytest.approx(285.714, abs=1e-3)
    np.testing.assert_allclose(got.t_s[1], 7 / 2000)
    np.testing.assert_array_equal(got.gyr_rad_s, rec.gyr_rad_s)
    assert not got.ref_valid[:50].any() and got.ref_valid[50:].all()
    assert got.first_valid_index() == 50
    assert not got.eval_mask[:50].any() and got.eval_mask[rec.t_s > 3.0][50:].all()


@pytest.mark.parametrize(
    "drop, override, message",
    [
        ("imu_gyr", None, "'imu_gyr' is missing"),
        (None, {"imu_acc": np.zeros((10, 3))}, "'acc_m_s2' must have shape"),
        (None, {"opt_quat": np.zeros((5, 4))}, "'opt_quat' must have shape"),
        (None, "nan", "'gyr_rad_s' has NaN"),
    ],
)
def test_broad_reader_names_the_defect(tmp_path, drop, override, message):
    rec = rotating_recording(duration_s=2.0)
    if override == "nan":
        gyr = rec.gyr_rad_s.copy()
        gyr[5, 1] = np.nan
        override = {"imu_gyr": gyr}
    path = write_broad(tmp_path / "02_bad.hdf5", rec, drop=drop, override=override)
    with pytest.raises(DataError, match=message) as info:
        read_broad_trial(path)
    assert "02_bad.hdf5" in str(info.value)


def test_broad_reader_refuses_a_non_hdf5_file(tmp_path):
    path = tmp_path / "03_text.hdf5"
    path.write_text("hello")
    with pytest.raises(DataError, match="03_text.hdf5.*not a readable HDF5"):
        read_broad_trial(path)


# ---- TUM-VI ---------------------------------------------------------------------------------

def write_tumvi(folder, rec, t0=1520530308.0, gt_rate_hz=120.0, dropout=(8.0, 9.5), imu_rows=None):
    folder.mkdir(parents=True, exist_ok=True)
    imu = folder / "dataset-room9_512_16.csv"
    rows = np.column_stack([rec.t_s + t0, rec.gyr_rad_s, rec.acc_m_s2]) if imu_rows is None else imu_rows
    np.savetxt(imu, rows, delimiter=",", fmt="%.9f",
               header="Time,angular_velocity.x,angular_velocity.y,angular_velocity.z,"
                      "linear_acceleration.x,linear_acceleration.y,linear_acceleration.z", comments="")
    t_gt = np.arange(0.0, rec.t_s[-1], 1 / gt_rate_hz)
    t_gt = t_gt[(t_gt < dropout[0]) | (t_gt > dropout[1])]
    k = np.searchsorted(rec.t_s, t_gt)
    q = rec.quat_ref[np.clip(k, 0, rec.n_samples - 1)]
    gt = np.column_stack([t_gt + t0, rec.pos_ref_m[k], q[:, 1], q[:, 2], q[:, 3], q[:, 0]])  # x, y, z, w
    np.savetxt(folder / "dataset-room9_512_16_gt.csv", gt, delimiter=",", fmt="%.9f",
               header="Time,transform.translation.x,transform.translation.y,transform.translation.z,"
                      "transform.rotation.x,transform.rotation.y,transform.rotation.z,transform.rotation.w",
               comments="")
    return imu


def test_tumvi_reader_slerps_and_masks_dropouts(tmp_path):
    rec = rotating_recording(rate_hz=200.0, duration_s=12.0)
    imu = write_tumvi(tmp_path, rec)
    got = read_tumvi_room(imu)
    assert got.meta["t0_unix_s"] == pytest.approx(1520530308.0)
    assert got.t_s[0] == 0.0
    in_dropout = (got.t_s > 8.0 + 0.011) & (got.t_s < 9.5 - 0.011)
    assert not got.ref_valid[in_dropout].any()
    assert got.ref_valid[(got.t_s > 1) & (got.t_s < 7.9)].all()
    # slerped truth close to the exact truth where valid (mocap at 120 Hz, smooth motion)
    v = got.ref_valid
    err = np.abs(np.sum(got.quat_ref[v] * rec.quat_ref[v], axis=1))
    assert np.rad2deg(2 * np.arccos(np.clip(err, 0, 1))).max() < 0.5


def test_tumvi_reader_names_missing_column_and_bad_time(tmp_path):
    rec = rotating_recording(rate_hz=200.0, duration_s=3.0)
    rows = np.column_stack([rec.t_s, rec.gyr_rad_s, rec.acc_m_s2])
    rows[10, 0] = rows[9, 0]  # repeated timestamp
    imu = write_tumvi(tmp_path / "a", rec, imu_rows=rows)
    with pytest.raises(DataError, match=r"dataset-room9_512_16.csv: column 'Time' is not strictly increasing at data row 11"):
        read_tumvi_room(imu)
    rows = np.column_stack([rec.t_s, rec.gyr_rad_s, rec.acc_m_s2])
    rows[4, 2] = np.nan
    imu = write_tumvi(tmp_path / "b", rec, imu_rows=rows)
    with pytest.raises(DataError, match="angular_velocity.* has NaN or Inf in 1 rows, first at data row 6"):
        read_tumvi_room(imu)
    gt = tmp_path / "b" / "dataset-room9_512_16_gt.csv"
    gt.write_text(gt.read_text().replace("transform.rotation.w", "transform.rotation.q", 1))
    rows[4, 2] = 0.0
    imu = write_tumvi(tmp_path / "c", rec, imu_rows=rows)
    gt = tmp_path / "c" / "dataset-room9_512_16_gt.csv"
    gt.write_text(gt.read_text().replace("transform.rotation.w", "rotation_w", 1))
    with pytest.raises(DataError, match="_gt.csv: column 'transform.rotation.w' is missing"):
        read_tumvi_room(imu)
    (tmp_path / "c" / "dataset-room9_512_16_gt.csv").unlink()
    with pytest.raises(DataError, match="_gt.csv: file not found"):
        read_tumvi_room(imu)


# ---- EuRoC / ASL ----------------------------------------------------------------------------

def write_euroc(folder, rec, imu_rows=None, gt_header=None):
    imu_dir = folder / "mav0" / "imu0"
    gt_dir = folder / "mav0" / "state_groundtruth_estimate0"
    imu_dir.mkdir(parents=True)
    gt_dir.mkdir(parents=True)
    t_ns = (1403636579758555392 + np.round(rec.t_s * 1e9)).astype(np.int64)
    if imu_rows is None:
        imu_rows = [[str(t)] + [f"{v:.12f}" for v in (*g, *a)] for t, g, a in zip(t_ns, rec.gyr_rad_s, rec.acc_m_s2)]
    head = ("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
            "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]")
    (imu_dir / "data.csv").write_text(head + "\n" + "\n".join(",".join(r) for r in imu_rows) + "\n")
    gt_head = gt_header or ("#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], "
                            "q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], "
                            "b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], "
                            "b_a_RS_S_z [m s^-2]")
    gt_rows = [[str(t)] + [f"{v:.12f}" for v in (*p, *q, *v, 0, 0, 0, 0, 0, 0)]
               for t, p, q, v in zip(t_ns, rec.pos_ref_m, rec.quat_ref, rec.vel_ref_m_s)]
    (gt_dir / "data.csv").write_text(gt_head + "\n" + "\n".join(",".join(r) for r in gt_rows) + "\n")
    return folder


def test_euroc_reader_on_a_good_folder(tmp_path):
    rec = rotating_recording(rate_hz=200.0, duration_s=5.0)
    got = read_euroc_folder(write_euroc(tmp_path / "MH_test", rec))
    assert got.rate_hz == 200.0 and got.n_samples == rec.n_samples
    np.testing.assert_allclose(got.gyr_rad_s, rec.gyr_rad_s, atol=1e-11)
    np.testing.assert_allclose(got.quat_ref, rec.quat_ref, atol=1e-9)
    assert got.ref_valid.all()
    assert [p.name for p, _ in find_recordings(tmp_path)] == ["MH_test"]


def test_euroc_reader_names_the_defect(tmp_path):
    rec = rotating_recording(rate_hz=200.0, duration_s=2.0)
    with pytest.raises(DataError, match=r"state_groundtruth_estimate0/data.csv: column 'q_w' is missing"):
        read_euroc_folder(write_euroc(tmp_path / "a", rec, gt_header="#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], "
                                      "r_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], "
                                      "v_RS_R_z [m s^-1], b1, b2, b3, b4, b5, b6"))
    rows = [["1000", "0", "0", "0", "0", "0", "9.8"], ["900", "0", "0", "0", "0", "0", "9.8"]]
    with pytest.raises(DataError, match=r"imu0/data.csv: column '#timestamp \[ns\]' is not strictly increasing"):
        read_euroc_folder(write_euroc(tmp_path / "b", rec, imu_rows=rows))
    rows = [["1000", "0", "0", "0", "0", "0", "9.8"], ["2000", "0", "nan", "0", "0", "0", "9.8"]]
    with pytest.raises(DataError, match=r"imu0/data.csv: column w_RS_S_\* has NaN"):
        read_euroc_folder(write_euroc(tmp_path / "c", rec, imu_rows=rows))
    with pytest.raises(DataError, match="imu0/data.csv: file not found"):
        read_euroc_folder(tmp_path / "nothing")


# ---- discovery ------------------------------------------------------------------------------

def test_find_recordings_reads_project_files_and_refuses_empty_folders(tmp_path):
    write_recording(rotating_recording(name="one", duration_s=2.0), tmp_path / "one")
    write_recording(rotating_recording(name="two", duration_s=2.0), tmp_path / "two")
    assert [r.name for r in iter_recordings(tmp_path)] == ["one", "two"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="holds no recordings"):
        find_recordings(tmp_path / "empty")


# ---- the real recordings ------------------------------------------------------------------

def test_all_22_broad_trials_load(broad_dir):
    recordings = list(iter_recordings(broad_dir))
    assert len(recordings) == 22
    for rec in recordings:
        assert rec.rate_hz == pytest.approx(285.714, abs=1e-3)
        assert 0.3 < rec.eval_mask.mean() < 0.9  # movement phase between the rests
        assert not rec.eval_mask[: int(20 * rec.rate_hz)].any()  # the first 25–45 s are rest
        assert rec.ref_valid.mean() > 0.8


def test_tumvi_rooms_load_with_mocap_dropouts_masked(tumvi_dir):
    recordings = {r.name: r for r in iter_recordings(tumvi_dir)}
    assert sorted(recordings) == [f"dataset-room{i}_512_16" for i in (1, 2, 3, 5)]
    room2 = recordings["dataset-room2_512_16"]
    assert 140 < room2.duration_s < 150
    # room 2 has a 2.5 s mocap gap: those IMU samples have no reference
    assert 0.8 < room2.ref_valid.mean() < 0.95
    assert np.all(np.isnan(room2.quat_ref[~room2.ref_valid]))


def test_a_training_configs_sensor_limits_refuse_recordings_beyond_them(tiny_uav_dir):
    """The quadrotor's recordings hold rates a 0.5 rad/s gyro cannot measure: training on them with that sensor
    named is refused before any step, naming the recording and the field; the default (any IMU) loads them."""
    from imuedge.core.errors import ConfigError
    from imuedge.train.config_schema import DataConfig
    from imuedge.train.training_data import load_split

    parts, _ = load_split(DataConfig(path=str(tiny_uav_dir)))
    assert sum(len(v) for v in parts.values()) == 3
    with pytest.raises(DataError, match=r"field 'gyr_rad_s' is beyond the sensor's full scale \(\|value\| > 0.5\)"):
        load_split(DataConfig(path=str(tiny_uav_dir), gyro_limit_rad_s=0.5))
    with pytest.raises(ConfigError, match="accel_limit_m_s2"):
        DataConfig(path=str(tiny_uav_dir), accel_limit_m_s2=0)
