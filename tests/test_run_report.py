"""``imuedge report``: a run's page, rendered by headless Chromium with every panel, and its attitude errors equal to
``imuedge eval``'s on the recording the vehicle saw."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("matplotlib")

from browser import CHROMIUM, NO_CHROMIUM, rendered_dom  # noqa: E402
from runtime_harness import REPO, SHIPPED_AUV_MODEL, auv_recording, save  # noqa: E402

from imuedge.cli import main  # noqa: E402
from imuedge.core.recording_file import read_recording  # noqa: E402
from imuedge.run_report import PANELS  # noqa: E402


def _replay(tmp_path, capsys, model, recording, *extra) -> tuple:
    source = save(recording, tmp_path / "source.imurec.npz")
    run = tmp_path / "run.imurec.npz"
    code = main(["replay", "--model", str(model), "--recording", str(source), "--out", str(run),
                 "--set", f"log.mcap={tmp_path / 'run.mcap'}", *extra])
    capsys.readouterr()
    assert code == 0
    return source, run


@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_the_report_of_a_replayed_run_shows_every_panel_in_headless_chromium(tmp_path, capsys):
    source, run = _replay(tmp_path, capsys, SHIPPED_AUV_MODEL, auv_recording(30.0, seed=8))
    out = tmp_path / "report"
    assert main(["report", str(run), "--reference", str(source), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "report.json").read_text())
    dom = rendered_dom(out / "report.html", tmp_path / "profile")
    assert re.search(r'id="render-check">6 of 6 pictures shown<', dom), dom[:500]
    for panel in PANELS:
        assert f'id="{panel}"' in dom, panel
    assert dom.count('data-rendered="yes"') == 6 and 'data-rendered="no"' not in dom
    shown = {m: float(v) for m, v in re.findall(r'data-metric="(\w+)" data-value="([^"]+)"', dom)}
    for name in ("total", "heading", "inclination"):
        assert shown[f"{name}_deg"] == summary["attitude_deg"][f"{name}_deg"]
        assert f"{name} {summary['attitude_deg'][f'{name}_deg']:.3f}°" in printed
    assert 0 < summary["attitude_deg"]["total_deg"] < 5.0 and summary["attitude_deg"]["n_samples"] > 500
    assert 0 <= summary["position_m"]["rmse"] < 1.0 and summary["deadline_misses"] == 0  # the track turned with the heading
    assert "models/ugdn_sim_auv/onnx" in dom and "estimator:" in dom  # the model directory and the config that ran
    assert "ships (its card)" in dom and "UGDN gyro denoiser" in dom
    # the MCAP alone gives the same numbers (its sample rows are the recording's)
    assert main(["report", str(tmp_path / "run.mcap"), "--reference", str(source), "--out", str(tmp_path / "m"), "--json"]) == 0
    from_mcap = json.loads(capsys.readouterr().out)
    assert from_mcap["attitude_deg"]["total_deg"] == pytest.approx(summary["attitude_deg"]["total_deg"], abs=1e-6)


def test_a_dataset_given_as_the_run_is_refused_with_what_to_give(tmp_path, capsys):
    path = save(auv_recording(5.0, seed=3), tmp_path / "dive.imurec.npz")
    assert main(["report", str(path)]) == 2
    assert "not a run's recording" in capsys.readouterr().err


def test_a_reference_at_another_rate_is_refused(tmp_path, capsys):
    source, run = _replay(tmp_path, capsys, SHIPPED_AUV_MODEL, auv_recording(20.0, seed=9))
    other = read_recording(source)
    other = other.__class__(**{**other.__dict__, "rate_hz": 200.0, "t_s": other.t_s / 2})
    assert main(["report", str(run), "--reference", str(save(other, tmp_path / "fast.imurec.npz"))]) == 2
    assert "by sample index" in capsys.readouterr().err


def test_the_reports_errors_equal_evals_row_of_the_shipped_pipeline_on_a_broad_trial(tmp_path, capsys, broad_dir):
    """The shipped BROAD pipeline (VQF 9D with its bias estimation) replayed from the reference's first attitude:
    the report's total / heading / inclination equal eval's ``vqf_9d`` row on the recording the vehicle saw."""
    from imuedge.train.datasets.broad import read_broad_trial
    from imuedge.train.evaluate_trained_models import attitude_scores, classical_attitudes
    from imuedge.train.evaluation.run_scores import run_with_reference

    trial = read_broad_trial(next(iter(sorted(broad_dir.glob("03_*.hdf5")))))  # a test trial of ugdn_broad
    start = int(np.flatnonzero(trial.eval_mask & trial.ref_valid)[0])
    window = trial.segment(start, start + 4000)
    first = ",".join(f"{v:.17g}" for v in window.quat_ref[0])
    source, run = _replay(tmp_path, capsys, REPO / "models" / "ugdn_broad" / "onnx", window,
                          "--set", f"estimator.initial_quat_wxyz=[{first}]")
    out = tmp_path / "report"
    assert main(["report", str(run), "--reference", str(source), "--out", str(out), "--json"]) == 0
    reported = json.loads(capsys.readouterr().out)["attitude_deg"]
    seen = run_with_reference(read_recording(run), read_recording(source))
    attitudes, notes = classical_attitudes(seen, rest_window_s=2.0)
    evaluated = attitude_scores(seen, {"vqf_9d": attitudes["vqf_9d"]}, notes)["vqf_9d"]
    print(f"BROAD {window.name}: report total {reported['total_deg']:.9f}° against eval's vqf_9d "
          f"{evaluated['total_deg']:.9f}° over {evaluated['n_samples']} rows")
    assert reported["n_samples"] == evaluated["n_samples"] > 3000
    for name in ("total_deg", "heading_deg", "inclination_deg"):
        assert reported[name] == pytest.approx(evaluated[name], abs=1e-6)


def test_health_is_on_the_samples_clock_when_the_replay_runs_faster_than_real_time(tmp_path, capsys):
    """A replay goes as fast as it can (30 s of samples in a few seconds of wall clock): the health panel's times
    are the rows each message had reached, so they span the run's 30 s, not the wall clock's few."""
    from imuedge.run_report import read_run

    _, run = _replay(tmp_path, capsys, SHIPPED_AUV_MODEL, auv_recording(30.0, seed=4))
    log = read_run(run)
    times = [t for t, _, _ in log.health_over_time]
    assert len(times) >= 2 and times == sorted(times)
    assert times[-1] >= 0.9 * log.recording.t_s[-1] and log.health_from == "run.mcap"


def test_a_run_whose_outputs_miss_the_references_evaluated_samples_still_gets_its_page(tmp_path, capsys):
    """16 s of a dive whose reference is evaluated from 20 s on: the page is written and says why nothing was scored
    (a wrong rate or a reference without an attitude is an error instead)."""
    recording = auv_recording(30.0, seed=8)
    source, run = _replay(tmp_path, capsys, SHIPPED_AUV_MODEL, recording, "--max-samples", "1600")
    out = tmp_path / "report"
    assert main(["report", str(run), "--reference", str(source), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "attitude not scored: no row of runtime is on a valid, evaluated reference sample" in said
    assert "Nothing scored:" in (out / "report.html").read_text() and (out / "attitude.png").is_file()
