"""``imuedge cv --backend ray`` on a real Ray cluster (``ray start --head`` on 127.0.0.1, 2 CPUs): the serial
run's metrics to 1e-9, a worker killed mid-task and its task retried, a half-finished folder resumed, and a
sweep through the same tasks. Needs the cluster extra (``pip install ".[cluster]"``)."""

import importlib.util
import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from process_killer import killing_one, process_ids

pytest.importorskip("torch")
if importlib.util.find_spec("ray") is None:  # not imported here: the cluster's token must be set first
    pytest.skip('Ray is the cluster extra: pip install ".[cluster]"', allow_module_level=True)

pytestmark = [pytest.mark.slow, pytest.mark.ray]

SEEDS = [0, 1]
FOLDS = 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_cluster():
    """A head node of 2 CPUs on this machine with token authentication, as a user starts one (Ray ≥ 2.61 will not
    start without a token; 2.60 turns it on where a token file exists); its address. The token is this module's
    own, given to the head and to this process (Ray reads it when it first connects), so ~/.ray is left alone."""
    ray_bin = Path(sys.executable).with_name("ray")
    port = _free_port()
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    saved = {key: os.environ.get(key) for key in auth}
    os.environ.update(auth)
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    started = subprocess.run([str(ray_bin), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                              "--num-cpus=2", "--include-dashboard=false", "--object-store-memory=100000000",
                              "--disable-usage-stats"], env=env, capture_output=True, text=True, timeout=120)
    try:
        assert started.returncode == 0, started.stderr[-2000:]
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([str(ray_bin), "stop", "--force"], env=env, capture_output=True, timeout=120)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@pytest.fixture(scope="module")
def cv_config(miscalibrated_gyro_dir, tmp_path_factory) -> Path:
    config = tmp_path_factory.mktemp("ray_cv") / "cv.yaml"
    config.write_text(json.dumps({
        "task": "gyro", "name": "cv_ray", "data": {"path": str(miscalibrated_gyro_dir), "rest_window_s": 2.0},
        "model": {"kind": "ugdn"}, "loss": {"scales_frames": [16, 32]},
        "optim": {"steps": 3, "batch_sequences": 2, "sequence_frames": 1024, "validate_every_steps": 1}}))
    return config


def _cv_arguments(config: Path, out: Path) -> list[str]:
    return ["cv", "--config", str(config), "--folds", "recordings", "--max-folds", str(FOLDS),
            "--seeds", *map(str, SEEDS), "--out", str(out), "--json"]


@pytest.fixture(scope="module")
def serial_cv(cv_config, tmp_path_factory) -> tuple[dict, Path]:
    from imuedge.cli import main

    out = tmp_path_factory.mktemp("serial") / "cv"
    assert main(_cv_arguments(cv_config, out)) == 0
    return json.loads((out / "cv.json").read_text()), out


def _assert_same_metrics(a: dict, b: dict) -> None:
    assert [(r["fold"], r["seed"]) for r in a["runs"]] == [(r["fold"], r["seed"]) for r in b["runs"]]
    for ra, rb in zip(a["runs"], b["runs"]):
        assert "failed" not in ra and "failed" not in rb, (ra.get("failed"), rb.get("failed"))
        assert ra["total_deg"].keys() == rb["total_deg"].keys()
        for row in ra["total_deg"]:
            assert abs(ra["total_deg"][row] - rb["total_deg"][row]) <= 1e-9, (ra["fold"], ra["seed"], row)


def test_a_cross_validation_on_a_ray_cluster_gives_the_serial_metrics(ray_cluster, cv_config, serial_cv, tmp_path, capsys):
    from imuedge.cli import main

    serial, _ = serial_cv
    assert len(serial["runs"]) == FOLDS * len(SEEDS)
    assert main(_cv_arguments(cv_config, tmp_path / "cv") + ["--backend", "ray", "--address", ray_cluster]) == 0
    on_ray = json.loads((tmp_path / "cv" / "cv.json").read_text())
    _assert_same_metrics(serial, on_ray)
    progress = [line for line in capsys.readouterr().err.splitlines() if line.startswith("[")]
    assert len(progress) == 4 and all("min left" in line for line in progress)


def _ray_task_pids() -> list[int]:
    """Ray workers running a task of ours (Ray sets a worker's title to ray::<function>)."""
    return process_ids(lambda _, cmdline: cmdline.startswith(b"ray::run_task"))


def test_a_worker_killed_mid_task_is_retried_and_the_run_completes(ray_cluster, cv_config, serial_cv, tmp_path):
    from imuedge.cli import main

    with killing_one(_ray_task_pids, settle_s=1.0) as killed:  # a second into the training, not its first line
        code = main(_cv_arguments(cv_config, tmp_path / "cv") + ["--backend", "ray", "--address", ray_cluster])
    assert code == 0 and len(killed) == 1, killed
    result = json.loads((tmp_path / "cv" / "cv.json").read_text())
    assert result["failed"] == []
    _assert_same_metrics(serial_cv[0], result)  # the retried task trained again from scratch: the same numbers


def test_a_half_finished_folder_resumes_on_ray_and_runs_only_what_is_missing(ray_cluster, cv_config, serial_cv, tmp_path, capsys):
    from imuedge.cli import main

    serial, serial_out = serial_cv
    out = tmp_path / "cv"
    shutil.copytree(serial_out, out)
    kept = [next((out / r["fold"]).glob(f"seed{r['seed']}_*")) / "result.json" for r in serial["runs"][1:3]]
    for r in (serial["runs"][0], serial["runs"][3]):
        (next((out / r["fold"]).glob(f"seed{r['seed']}_*")) / "result.json").unlink()
    kept_mtimes = [p.stat().st_mtime_ns for p in kept]
    assert main(_cv_arguments(cv_config, out) + ["--backend", "ray", "--address", ray_cluster]) == 0
    err = capsys.readouterr().err.splitlines()
    assert any(line.startswith("resuming: 2 of 4 tasks") for line in err)
    ran = [line for line in err if line.startswith("[")]
    assert len(ran) == 2 and ran[0].startswith("[3/4]") and ran[1].startswith("[4/4]")
    assert [p.stat().st_mtime_ns for p in kept] == kept_mtimes
    _assert_same_metrics(serial, json.loads((out / "cv.json").read_text()))


def test_a_sweep_on_ray_scores_each_setting_by_the_cross_validation_and_ranks_them(ray_cluster, cv_config, serial_cv,
                                                                                    tmp_path, capsys):
    from imuedge.cli import main

    serial, _ = serial_cv
    out = tmp_path / "sweep"
    assert main(["sweep", "--config", str(cv_config), "--folds", "recordings", "--max-folds", str(FOLDS),
                 "--seeds", "0", "--grid", "optim.steps=3,2", "--out", str(out),
                 "--backend", "ray", "--address", ray_cluster]) == 0
    table = capsys.readouterr().out
    result = json.loads((out / "sweep.json").read_text())
    assert [s["setting"] for s in result["settings"]] != [] and len(result["settings"]) == 2
    values = [s["rank_value"] for s in result["settings"]]
    assert values == sorted(values)  # best first
    three_steps = next(s for s in result["settings"] if s["setting"] == ["optim.steps=3"])
    per_run = [r for r in serial["runs"] if r["seed"] == 0]  # the same tasks as the serial cv's seed 0
    swept = json.loads((out / three_steps["folder"] / "cv.json").read_text())
    _assert_same_metrics({"runs": per_run}, swept)
    assert table.splitlines()[0].startswith("sweep of") and "optim.steps=2" in table and "optim.steps=3" in table


def test_a_task_that_fails_on_both_tries_on_ray_is_reported_with_its_error(ray_cluster, cv_config, tmp_path):
    import dataclasses

    from imuedge.train.cross_validation import Execution, cross_validate, format_cv, make_folds
    from imuedge.train.run import resolve_config

    cfg = resolve_config(str(cv_config), [])
    good = make_folds("recordings", cfg.data.path, cfg.data.rest_window_s)[0]
    bad = dataclasses.replace(good, name="9_missing", test=("no_such_recording",))
    result = cross_validate(cfg, [good, bad], [0], tmp_path / "cv", progress=lambda _: None,
                            execution=Execution(backend="ray", address=ray_cluster))
    assert [f["fold"] for f in result["failed"]] == ["9_missing"]
    assert "no_such_recording" in result["failed"][0]["error"] and "failed twice" in result["failed"][0]["error"]
    assert result["summary"]["rest_calibrated"]["runs"] == 1
    assert "FAILED 9_missing seed 0" in format_cv(result)
