"""``imuedge demo`` end to end on short dives: every stage runs, the report has every figure it promises."""

import json

import pytest
from browser import CHROMIUM, rendered_dom

pytest.importorskip("torch")


@pytest.mark.slow
def test_demo_runs_every_stage_and_writes_the_report(tmp_path, capsys):
    from imuedge.cli import main

    assert main(["demo", "--out", str(tmp_path / "demo"), "--minutes", "0.5"]) == 0
    report = json.loads((tmp_path / "demo" / "report.json").read_text())
    text = (tmp_path / "demo" / "report.md").read_text()
    aoe = report["scores"]["aoe_deg"]
    assert set(aoe) == {"raw", "rest_calibrated", "ugdn_float_runtime", "ugdn_int8", "sins_fog"}
    assert aoe["ugdn_float_runtime"] < aoe["raw"]
    assert report["runtime"]["health"]["lost_samples"] == 0 and report["samples_missing_from_runtime"] == 0
    assert report["parity"]["variants"]["onnx_float_T1"]["errors"]["gyr_corrected_rad_s"]["max_abs"] <= 1e-5
    assert "latency p50" in text and "DVL dead-reckoning APE" in text
    for plot in ("orientation_error.png", "dvl_dead_reckoning.png"):
        assert (tmp_path / "demo" / "plots" / plot).stat().st_size > 1000
    assert (tmp_path / "demo" / "runtime.blf").stat().st_size > 0
    captured = capsys.readouterr()
    err = captured.err
    summary = captured.out[captured.out.index("imuedge demo: "):].splitlines()
    assert len(summary) == 4 and "UGDN as the runtime sent it" in summary[1]  # the end is a few lines, not report.md
    assert err.count("streaming demo into imuedge run:") >= 5  # a line every 5 s of the 30-s stream (and its end)
    assert "Please check if the model is already quantized" not in err  # onnxruntime's note a user cannot act on
    page = tmp_path / "demo" / "run_report" / "report.html"
    assert report["run_report"]["attitude_deg"]["total_deg"] < 5.0 and "run_report/report.html" in text
    if CHROMIUM is not None:
        dom = rendered_dom(page, tmp_path / "profile")
        assert "6 of 6 pictures shown" in dom and 'data-metric="total_deg"' in dom
