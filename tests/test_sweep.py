"""``imuedge sweep``: the grid and its random draw, ranking best first, the table, and a tiny sweep on this
machine that writes each setting's cv.json and resumes."""

import json

import pytest

from imuedge.core.errors import ConfigError


def test_a_grid_is_every_combination_in_order_and_a_random_draw_a_repeatable_subset():
    from imuedge.train.sweep import parse_grid, settings_of

    grid = parse_grid(["optim.lr=1e-3, 3e-3", "model.dropout=0,0.1,0.2"])
    assert grid == {"optim.lr": ["1e-3", "3e-3"], "model.dropout": ["0", "0.1", "0.2"]}
    every = settings_of(grid)
    assert [s.overrides for s in every][:2] == [("optim.lr=1e-3", "model.dropout=0"), ("optim.lr=1e-3", "model.dropout=0.1")]
    assert len(every) == 6 and len({s.folder for s in every}) == 6
    drawn = settings_of(grid, samples=3, sample_seed=4)
    assert len(drawn) == 3 and set(drawn) <= set(every) and drawn == settings_of(grid, samples=3, sample_seed=4)
    assert settings_of(grid, samples=10) == every


@pytest.mark.parametrize("items", [[], ["optim.lr"], ["optim.lr="], ["=1,2"], ["data.path=a,b"], ["optim.lr=1", "optim.lr=2"],
                                   ["seed=1,2"], ["out=a,b"], ["threads=1,2"]])
def test_a_bad_grid_is_refused_by_name(items):
    from imuedge.train.sweep import parse_grid

    with pytest.raises(ConfigError):
        parse_grid(items)


def test_every_setting_has_its_own_folder_whatever_its_names_length():
    """Settings whose names agree on their first 200 characters, or differ only in characters a file name cannot
    hold, still get a folder each (the overrides' hash)."""
    from imuedge.train.sweep import MAX_FOLDER_CHARACTERS, Setting

    long_name = "model.args.note=" + "x" * 250
    settings = [Setting((long_name, "optim.lr=1e-3")), Setting((long_name, "optim.lr=0.1")),
                Setting(("optim.note=a b",)), Setting(("optim.note=a_b",)), Setting(("optim.lr=1e-3",))]
    folders = [s.folder for s in settings]
    assert len(set(folders)) == len(folders) and all(len(f) <= MAX_FOLDER_CHARACTERS for f in folders)
    assert folders[-1] == "optim.lr=1e-3"  # a short, plain name stays readable
    assert Setting((long_name, "optim.lr=0.1")).folder == folders[1]  # the same setting finds its folder again


def test_settings_rank_best_first_by_their_best_model_row_or_the_row_asked():
    from imuedge.train.sweep import format_sweep, rank

    def summary(model_vqf, model):
        return {"rest_calibrated+vqf": {"mean": 3.0, "std": 1.0}, "model+vqf": {"mean": model_vqf, "std": 0.5},
                "model": {"mean": model, "std": 0.5}}

    rows = [{"setting": ["a=1"], "folder": "a=1", "summary": summary(2.5, 4.0), "failed": []},
            {"setting": ["a=2"], "folder": "a=2", "summary": summary(2.8, 2.0), "failed": []},
            {"setting": ["a=3"], "folder": "a=3", "summary": {}, "failed": [{"fold": "0_x", "seed": 0, "error": "E"}]}]
    assert [r["setting"] for r in rank(rows, None)] == [["a=2"], ["a=1"], ["a=3"]]  # a=2's best model row is 2.0
    assert [r["setting"] for r in rank(rows, "model+vqf")] == [["a=1"], ["a=2"], ["a=3"]]
    table = format_sweep({"config": "c", "folds": ["0_x"], "seeds": [0], "metric": "total_deg", "rank_by": "model+vqf",
                          "settings": rank(rows, "model+vqf")})
    lines = table.splitlines()
    assert lines[2].startswith("a=1") and "2.500 ± 0.500" in lines[2] and lines[4].startswith("a=3")
    assert lines[-1] == "FAILED a=3: 0_x seed 0: E"


def test_a_backend_that_cannot_run_is_refused_before_any_work(monkeypatch):
    import sys

    from imuedge.train.cross_validation import Execution

    with pytest.raises(ConfigError, match="needs --backend ray"):
        Execution(address="auto")
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match=r"imuedge\[cluster\]"):
        Execution(backend="ray")


@pytest.mark.slow
def test_a_tiny_sweep_cross_validates_each_setting_and_a_rerun_resumes(miscalibrated_gyro_dir, tmp_path, capsys):
    pytest.importorskip("torch")
    from imuedge.cli import main

    config = tmp_path / "c.yaml"
    config.write_text(json.dumps({
        "task": "gyro", "name": "sweep_smoke", "data": {"path": str(miscalibrated_gyro_dir), "rest_window_s": 2.0},
        "model": {"kind": "gyro_calibration"}, "loss": {"scales_frames": [16, 32]},
        "optim": {"steps": 3, "batch_sequences": 2, "sequence_frames": 1024, "validate_every_steps": 1}}))
    argv = ["sweep", "--config", str(config), "--folds", "recordings", "--max-folds", "1", "--seeds", "0",
            "--grid", "optim.lr=1e-3,1e-2", "--out", str(tmp_path / "sweep"), "--workers", "2"]
    assert main(argv) == 0
    first = capsys.readouterr()
    result = json.loads((tmp_path / "sweep" / "sweep.json").read_text())
    assert sorted(s["folder"] for s in result["settings"]) == ["optim.lr=1e-2", "optim.lr=1e-3"]
    for s in result["settings"]:
        cv = json.loads((tmp_path / "sweep" / s["folder"] / "cv.json").read_text())
        assert cv["summary"] == s["summary"] and len(cv["runs"]) == 1 and "rest_calibrated+vqf" in s["summary"]
    assert len([line for line in first.err.splitlines() if line.startswith("[")]) == 2
    assert "optim.lr=1e-3" in first.out and "optim.lr=1e-2" in first.out
    assert main(argv) == 0
    again = capsys.readouterr()
    assert "resuming: 2 of 2 tasks" in again.err and not [line for line in again.err.splitlines() if line.startswith("[")]
    assert json.loads((tmp_path / "sweep" / "sweep.json").read_text())["settings"] == result["settings"]
