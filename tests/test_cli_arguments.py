"""Bad command lines end in one clear message and exit status 2, never a traceback: counts and durations
out of range (zero no longer means "default"), missing files, unwritable outputs, a journal that is not one."""

import pytest

from imuedge.cli import main

BAD = [
    ["parity", "--model", "m", "--data", "d", "--max-frames", "0"],
    ["bench", "--calls", "-5"],
    ["bench", "--runtime-minutes", "nan"],
    ["bench", "--variants", "uav=plain+turbo"],
    ["bench", "--variants", "rov=plain"],
    ["bench", "--from-json", "no/such/bench_results.json"],
    ["convert", "x.bag", "--out", "y.imurec.npz", "--gyro-limit-rad-s", "0"],
    ["sim", "generate", "--preset", "uav", "--sequences", "0", "--out", "x"],
    ["sim", "generate", "--preset", "uav", "--minutes", "-1", "--out", "x"],
    ["sim", "stream", "--preset", "uav", "--speed", "-2"],
    ["quantize", "--model", "m", "--calibration-data", "d", "--calibration-frames", "nan"],
    ["export", "--model", "m", "--out", "o", "--chunks", "0"],
    ["cv", "--config", "c", "--max-folds", "0"],
    ["cv", "--config", "c", "--out", "o", "--backend", "dask"],
    ["cv", "--config", "configs/gyro_calibration_broad.yaml", "--out", "o", "--address", "auto"],
    ["sweep", "--config", "configs/gyro_calibration_broad.yaml", "--out", "o", "--grid", "optim.lr"],
    ["sweep", "--config", "configs/gyro_calibration_broad.yaml", "--out", "o", "--grid", "data.path=a,b"],
    ["sweep", "--config", "configs/gyro_calibration_broad.yaml", "--out", "o", "--grid", "optim.lr=1,2",
     "--grid", "optim.lr=3"],
    ["soak", "--minutes", "0"],
    ["eval", "--model", "no/such/model", "--data", "no/such/data"],
    ["parity", "--model", "no/such/model", "--data", "no/such/data"],
    ["run", "--config", "no/such/config.yaml"],
    ["train", "--config", "configs/ugdn_sim_auv.yaml", "--set", "optim.steps=0"],
]


@pytest.mark.parametrize("argv", BAD, ids=lambda a: " ".join(a[:4]))
def test_a_bad_command_line_is_one_clear_error(argv, capsys):
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert "error:" in err and "Traceback" not in err, err


def test_recover_refuses_a_file_that_is_not_a_journal(tmp_path, capsys):
    bogus = tmp_path / "x.imurec.journal"
    bogus.write_bytes(b"\\x00\\x01 not json\\n")
    assert main(["recover", str(bogus)]) == 2
    assert "not an imuedge recording journal" in capsys.readouterr().err


def test_the_bench_tables_are_regenerated_from_the_saved_result(capsys):
    """README's and docs/benchmarks.md's tables come from docs/bench_results.json: every run in it is a row."""
    import json
    from pathlib import Path

    saved = Path(__file__).resolve().parents[1] / "docs" / "bench_results.json"
    assert main(["bench", "--from-json", str(saved), "--markdown"]) == 0
    out = capsys.readouterr().out
    assert "| runtime run |" in out
    assert all(f"| {label} (" in out for label in json.loads(saved.read_text())["runtime"])


def test_a_bench_runtime_run_shorter_than_the_presets_rest_is_refused_before_any_work(capsys):
    from imuedge.cli import main

    assert main(["bench", "--runtime-minutes", "0.25"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "rests 20 s at start" in err, err


def test_run_stops_when_told_and_prints_a_short_summary_or_the_json(tmp_path):
    """``--until-source-ends`` and ``--duration`` are the config's stop keys; the end of a run is a few lines unless
    ``--json``."""
    import json
    import subprocess
    import sys

    base = [sys.executable, "-m", "imuedge.cli", "run", "--config", "configs/runtime_auv_slcan.yaml",
            "--set", "source.can.interface=virtual", "--set", f"source.can.channel=idle-{tmp_path.name}",
            "--set", f"log.recording={tmp_path / 'r.imurec.npz'}", "--set", f"log.mcap={tmp_path / 'r.mcap'}"]
    short = subprocess.run([*base, "--until-source-ends", "0.5"], capture_output=True, text=True, timeout=120)
    assert short.returncode in (0, 1), short.stderr[-1500:]
    assert "samples processed 0" in short.stdout and "--json prints the whole summary" in short.stdout
    assert len(short.stdout.splitlines()) <= 8
    whole = subprocess.run([*base, "--duration", "0.5", "--json"], capture_output=True, text=True, timeout=120)
    summary = json.loads(whole.stdout)
    assert summary["health"]["samples_ok"] == 0 and 0.4 < summary["loop_wall_s"] < 5.0
