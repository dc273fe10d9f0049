"""``imuedge train`` and ``imuedge eval`` from the command line on tiny simulated sets: the tables
the issue names appear with the trained model beside the baselines, and the plots are written."""

import json

import pytest

pytest.importorskip("torch")

from imuedge.cli import main  # noqa: E402


def _write_gyro_config(path, data_dir, out):
    path.write_text(
        "task: gyro\nname: tiny\nthreads: 1\n"
        f"out: {out}\ndata: {{path: {data_dir}}}\nmodel: {{kind: ugdn}}\n"
        "optim: {steps: 3, batch_sequences: 2, sequence_frames: 1024, restart_period_steps: 10}\n")


@pytest.mark.slow
def test_train_then_eval_prints_tables_4_to_6_and_writes_plots(tiny_auv_dir, tmp_path, capsys):
    config = tmp_path / "tiny.yaml"
    _write_gyro_config(config, tiny_auv_dir, tmp_path / "model")
    assert main(["train", "--config", str(config), "--no-progress"]) == 0
    assert main(["eval", "--model", str(tmp_path / "model"), "--data", str(tiny_auv_dir), "--plots", str(tmp_path / "plots")]) == 0
    text = capsys.readouterr().out
    assert "UGDN Table 4" in text and "UGDN Tables 5–6" in text
    for method in ("raw", "rest_calibrated", "mahony", "vqf_6d", "ugdn", "sins_fog"):
        assert f"MEAN of 1                 {method}"[:9] in text and method in text
    names = {p.name for p in (tmp_path / "plots").iterdir()}
    assert {"orientation_error_auv_002.png", "trajectory_auv_002.png", "orientation_error_cdf.png"} <= names


@pytest.mark.slow
def test_eval_json_has_dvl_rows_for_sins_and_the_model(tiny_auv_dir, tmp_path, capsys):
    config = tmp_path / "tiny.yaml"
    _write_gyro_config(config, tiny_auv_dir, tmp_path / "model")
    main(["train", "--config", str(config), "--no-progress"])
    capsys.readouterr()
    assert main(["eval", "--model", str(tmp_path / "model"), "--data", str(tiny_auv_dir), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    dvl = data["mean"]["dvl"]
    assert dvl["sins_fog"]["ape_rmse_m"] < dvl["raw"]["ape_rmse_m"]  # a FOG attitude beats raw MEMS integration
    assert {"ugdn", "rest_calibrated"} <= set(dvl)


def test_eval_refuses_a_model_trained_at_another_rate(tiny_auv_dir, tiny_uav_dir, tmp_path, capsys):
    config = tmp_path / "tiny.yaml"
    _write_gyro_config(config, tiny_auv_dir, tmp_path / "model")
    main(["train", "--config", str(config), "--no-progress"])
    (tiny_uav_dir / "split.json").read_text()
    assert main(["eval", "--model", str(tmp_path / "model"), "--data", str(tiny_uav_dir), "--split", "all"]) == 2
    assert "trained at 100 Hz" in capsys.readouterr().err


def test_eval_says_what_to_do_without_the_test_recordings_and_which_rows_it_left_out(tiny_auv_dir, tmp_path, capsys):
    import shutil

    config = tmp_path / "tiny.yaml"
    _write_gyro_config(config, tiny_auv_dir, tmp_path / "model")
    main(["train", "--config", str(config), "--no-progress"])
    split = json.loads((tmp_path / "model" / "metrics.json").read_text())["split"]
    only_training, only_test = tmp_path / "only_training", tmp_path / "only_test"
    for folder, names in ((only_training, split["train"]), (only_test, split["test"])):
        folder.mkdir()
        for name in names:
            shutil.copy(tiny_auv_dir / f"{name}.imurec.npz", folder)
    capsys.readouterr()
    assert main(["eval", "--model", str(tmp_path / "model"), "--data", str(only_training)]) == 2
    assert "add --split all" in capsys.readouterr().err
    assert main(["eval", "--model", str(tmp_path / "model"), "--data", str(only_test)]) == 0
    out = capsys.readouterr()
    assert "the classical_calibration rows are left out" in out.out and "eval: scoring recordings" in out.err
