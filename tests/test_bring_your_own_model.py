"""Bring your own model: ordinary causal PyTorch modules converted to streaming steps that equal the module, the
shipped kinds through the same converter, every unstreamable construct refused by name, the int8 quality bound,
and the words for a model that learned nothing."""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

from imuedge.cli import main  # noqa: E402
from imuedge.export.module_check import FLOAT_TOLERANCE, check_graphs_against_module  # noqa: E402
from imuedge.export.streaming_converter import NotStreamable, convert, lookahead_frames  # noqa: E402
from imuedge.export.streaming_onnx import gyro_graph  # noqa: E402
from imuedge.train.models.contract import GyroNetwork, load_class  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples" / "gyro_nets.py"
REFUSALS = Path(__file__).resolve().parent / "byom_refusals.py"
sys.path.insert(0, str(REFUSALS.parent))
from byom_refusals import REFUSED  # noqa: E402


def _example(name: str, **args):
    torch.manual_seed(0)
    return GyroNetwork(load_class(f"{EXAMPLES}:{name}")(**args), "correction").eval()


def _shipped(kind: str, **args):
    from imuedge.train.models import build_model

    torch.manual_seed(0)
    model = build_model(kind, args).eval()
    with torch.no_grad():  # away from the zero start, so the network's part is checked too
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.normal_(0, 0.1)
                m.running_var.uniform_(0.5, 1.5)
    return model


ZOO = {
    "CausalTcn": lambda: _example("CausalTcn"),
    "GruNet": lambda: _example("GruNet"),
    "SeparableConvLstm": lambda: _example("SeparableConvLstm"),
    "GatedTcn": lambda: _example("GatedTcn"),
    "ugdn": lambda: _shipped("ugdn"),
    "ugdn_small_1_lstm_layer_relu_layernorm": lambda: _shipped("ugdn", channels=[8, 16, 3], kernel=5, dilations=[1, 2, 1],
                                                                  lstm_layers=1, activation="relu", norm="layer"),
    "ugdn_wide_lstm": lambda: _shipped("ugdn", channels=[16, 32, 8], kernel=3, dilations=[1, 4, 1], lstm_hidden=16),
    "gyros_net": lambda: _shipped("gyros_net"),
    "gyros_net_small_silu": lambda: _shipped("gyros_net", channels=[8, 16], kernel=3, dilations=[1, 8], activation="silu"),
    "gyro_calibration": lambda: _shipped("gyro_calibration"),
}


@pytest.mark.parametrize("name", sorted(ZOO))
def test_every_zoo_model_streams_as_its_module_does(name):
    """T = 1, T = 10 and the whole-recording graph against module(imu) over 6,000 frames, float."""
    model = ZOO[name]()
    step, sequence = gyro_graph(model, "step"), gyro_graph(model, "sequence")
    errors = check_graphs_against_module(step, sequence, (1, 10), 100.0)
    print(name, {k: f"{v:.2e}" for k, v in errors.items()})
    assert set(errors) == {"T = 1 step", "T = 10 step", "whole-recording graph"}
    assert max(errors.values()) <= FLOAT_TOLERANCE


def test_receptive_field_is_measured_from_the_graph():
    assert convert(_example("CausalTcn"), ["y"]).receptive_field_frames == 1 + 2 * (1 + 2 + 4 + 8)
    assert convert(_shipped("gyros_net"), ["y"]).receptive_field_frames == 1 + 6 * (1 + 4 + 16 + 64)
    assert convert(_example("GruNet"), ["y"]).receptive_field_frames is None  # recurrent: unbounded


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_an_unstreamable_construct_is_refused_naming_its_layer(name):
    path, why = REFUSED[name]
    with pytest.raises(NotStreamable) as refused:
        convert(GyroNetwork(load_class(f"{REFUSALS}:{name}")(), "correction"), ["y"])
    message = str(refused.value)
    print(message)
    assert why in message
    if "ahead" not in why:  # the causality probe names the class and k; the converter the layer
        assert path in message


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_export_of_a_refused_module_is_one_error_line_exit_2_nothing_written(name, tmp_path, capsys):
    weights = tmp_path / "w.pt"
    torch.save(load_class(f"{REFUSALS}:{name}")().state_dict(), weights)
    out = tmp_path / "onnx"
    assert main(["export", "--module", f"{REFUSALS}:{name}", "--weights", str(weights), "--out", str(out)]) == 2
    # one error line; before it only export's progress lines (what it was doing when it refused)
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("export: ")]
    assert len(err) == 1 and err[0].startswith("imuedge export: error:") and "Traceback" not in err[0], err
    assert not out.exists()


def test_the_causality_probe_names_how_far_a_module_looks_ahead():
    module = GyroNetwork(load_class(f"{REFUSALS}:SymmetricPadding")(), "correction")
    assert lookahead_frames(module) == 2
    with pytest.raises(NotStreamable, match="looks 2 frames ahead"):
        convert(module, ["y"])
    assert lookahead_frames(_example("CausalTcn")) == 0


def test_a_changed_class_source_is_one_clear_error(tmp_path):
    from imuedge.export.module_export import export_user_module
    from imuedge.train.checkpoint import load_model

    source = tmp_path / "nets.py"
    shutil.copy(EXAMPLES, source)
    torch.save(load_class(f"{source}:GruNet")(hidden=8, layers=1).state_dict(), tmp_path / "w.pt")
    (tmp_path / "args.yaml").write_text("hidden: 8\nlayers: 1\n")
    manifest = export_user_module(f"{source}:GruNet", tmp_path / "w.pt", tmp_path / "onnx", tmp_path / "args.yaml")
    assert manifest.model_kind.value == "gyro_network" and manifest.source_checkpoint.model_class.endswith("nets.py:GruNet")
    load_model(tmp_path / "onnx-checkpoint")  # as written: loads
    source.write_text(source.read_text().replace("self.head(features)", "self.head(features) * 2"))
    for module_name in [m for m in sys.modules if m.startswith("imuedge_user_nets")]:
        del sys.modules[module_name]
    with pytest.raises(Exception, match="has changed since this checkpoint was trained"):
        load_model(tmp_path / "onnx-checkpoint")


@pytest.mark.parametrize("shipped", ["ugdn_sim_auv", "dpi_lstm_stateful_sim_uav"])
def test_a_shipped_model_through_the_converter_equals_the_shipped_files(shipped, tmp_path):
    """Re-exported through the converter: every output equals today's step files to 1e-6, no more nodes."""
    import onnx

    from imuedge.core.model_directory import open_model_directory
    from imuedge.core.onnx_session import open_session
    from imuedge.core.stateful_step import stream_through
    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.export.module_check import check_frames

    export_model_dir(REPO / "models" / shipped, tmp_path / "onnx", allow_worse=True)
    old, new = open_model_directory(REPO / "models" / shipped / "onnx"), open_model_directory(tmp_path / "onnx")
    imu = check_frames(old.manifest.sample_rate_hz)
    for name, chunk in (("model.onnx", 1), ("model.T10.onnx", 10)):
        a = stream_through(open_session(old.path / name), old.manifest, imu, chunk).outputs
        b = stream_through(open_session(new.path / name), new.manifest, imu, chunk).outputs
        assert max(float(np.max(np.abs(a[k] - b[k]))) for k in a) <= 1e-6
        assert len(onnx.load(new.path / name).graph.node) <= len(onnx.load(old.path / name).graph.node)
    if shipped == "ugdn_sim_auv":
        warnings = new.manifest.learned["warnings"]
        assert any("the gain is the learned calibration matrix" in w for w in warnings), warnings


def test_an_identity_step_is_named_at_export_and_by_verify(tmp_path, capsys):
    from imuedge.runtime.verify_model import format_verify, verify_model

    torch.save({}, tmp_path / "w.pt")
    assert main(["export", "--module", "imuedge.train.models.gyro_calibration:GyroCalibration", "--weights",
                 str(tmp_path / "w.pt"), "--output", "rates", "--out", str(tmp_path / "onnx")]) == 2  # no weights: refused
    torch.save(load_class("imuedge.train.models.gyro_calibration:GyroCalibration")().state_dict(), tmp_path / "w.pt")
    assert main(["export", "--module", "imuedge.train.models.gyro_calibration:GyroCalibration", "--weights",
                 str(tmp_path / "w.pt"), "--output", "rates", "--out", str(tmp_path / "onnx")]) == 0
    assert "warning: the step computes the identity" in capsys.readouterr().out
    assert "note: the step computes the identity" in format_verify(verify_model(tmp_path / "onnx"))


def test_verify_fails_an_int8_file_outside_the_quality_bound_even_with_renewed_hashes(tmp_path):
    """A broken 'int8' twin (a float step with one bias moved by 0.39 rad/s) listed with fresh hashes: the bound is
    the quality bound, not the file's own error, so verify fails it and quantize's renewal refuses it."""
    import onnx
    from onnx import numpy_helper

    from imuedge.core.errors import ModelError
    from imuedge.core.golden_file import read_golden
    from imuedge.core.manifest import FileEntry, FileRole
    from imuedge.core.model_directory import open_model_directory
    from imuedge.export.golden_vectors import golden_entry, renew_int8_tolerances
    from imuedge.export.module_export import export_user_module
    from imuedge.runtime.verify_model import verify_model

    torch.save(load_class(f"{EXAMPLES}:CausalTcn")().state_dict(), tmp_path / "w.pt")
    out = tmp_path / "onnx"
    export_user_module(f"{EXAMPLES}:CausalTcn", tmp_path / "w.pt", out, chunks=(1,))
    graph = onnx.load(out / "model.onnx")
    final = next(n for n in graph.graph.node if "gyr_corrected_rad_s" in n.output)  # the output's own Add
    bias = next(i for i in graph.graph.initializer if i.name in final.input)
    bias.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(bias) + np.float32(0.39), bias.name))
    onnx.save(graph, out / "model.int8.onnx")
    directory = open_model_directory(out)
    int8 = {"model.int8.onnx": FileEntry(FileRole.STREAMING_STEP_INT8, chunk_frames=1, quantized_from="model.onnx")}
    with_int8 = directory.manifest.with_files(int8)
    with_int8.write(out)
    imu, reference, record = read_golden(open_model_directory(out))
    with pytest.raises(ModelError, match="outside the int8 quality bound"):
        renew_int8_tolerances(out)
    with_int8.with_files({"golden.npz": golden_entry(open_model_directory(out), imu, reference, record)}).write(out)
    report = verify_model(out)
    rows = {r["file"]: r for r in report["files"]}
    assert rows["model.onnx"]["passed"] and not rows["model.int8.onnx"]["passed"] and not report["passed"]
    assert rows["model.int8.onnx"]["tolerance"]["gyr_corrected_rad_s"] == 0.01
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["files"]["golden.npz"]["golden"]["int8_bound"]["default_rate_rad_s"] == 0.01


@pytest.mark.slow
@pytest.mark.parametrize("name", ["CausalTcn", "GruNet", "SeparableConvLstm", "GatedTcn"])
def test_a_users_module_goes_from_train_config_to_imuedge_run_over_slcan(name, tiny_auv_dir, tmp_path):
    """No code of the user's beyond the module file: a config naming the class, `imuedge train`, export, quantize,
    verify, and `imuedge run` over slcan on a pty — 2,000 samples, none lost, each output the offline module's."""
    from runtime_harness import LoopThread, offline_rates, runtime_config, save, start_node, wired

    from imuedge.runtime.verify_model import verify_model
    from imuedge.train.datasets.load import iter_recordings

    config = tmp_path / "mine.yaml"
    config.write_text(f"task: gyro\nname: {name}\ndata: {{path: {tiny_auv_dir}}}\n"
                      f"model: {{class: '{EXAMPLES}:{name}', output: correction}}\n"
                      "optim: {steps: 2, batch_sequences: 2, sequence_frames: 1024}\n")
    model, out = tmp_path / "m", tmp_path / "onnx"
    assert main(["train", "--config", str(config), "--out", str(model)]) == 0
    assert main(["export", "--model", str(model), "--out", str(out), "--allow-worse"]) == 0
    # a node set outside the int8 quality bound (CausalTcn's static Conv: 0.04 rad/s off at 28 rad/s) is not chosen
    assert main(["quantize", "--model", str(out), "--calibration-data", str(tiny_auv_dir), "--calibration-frames", "3000",
                 "--test-frames", "3000"]) == 0
    assert verify_model(out)["passed"]
    choice = json.loads((out / "manifest.json").read_text())["precision_choice"]
    assert all(c["within_int8_bound"] for c in choice["candidates"] if c["chosen"])
    recording = next(iter(iter_recordings(tiny_auv_dir))).head(2000)
    link = tmp_path / "slcan"
    node = start_node(["--replay", str(save(recording, tmp_path / "r.imurec.npz")), "--transport", "can", "--interface",
                       "slcan-pty", "--link", str(link), "--speed", "4", "--linger-s", "1.5"], link)
    # float: the reference is the float module (int8 is chosen where it measured faster, which a loaded machine decides)
    loop = LoopThread(runtime_config(out, tmp_path, interface="slcan", channel=link, deadline_s=0.05, precision="float")).start()
    summary = loop.join()
    node.communicate(timeout=30)
    health = summary["health"]
    assert health["samples_ok"] == 2000 and health["lost_samples"] == 0
    rec = loop.recording()
    model_rows = ~rec.extras["fallback"]
    assert model_rows.mean() >= 0.99
    reference = offline_rates(out, wired(recording, "can"))
    assert np.max(np.abs(rec.extras["rate_out_rad_s"][model_rows] - reference[model_rows])) <= 1e-5


@pytest.mark.slow
def test_bench_times_a_users_model_directory(tmp_path):
    """`imuedge bench --models DIR` over a directory of the user's own: no shipped names needed, the eager row from
    the class's whole-sequence forward."""
    from imuedge.export.module_export import export_user_module
    from imuedge.export.step_bench import bench_models

    root = tmp_path / "models" / "gru"
    torch.save(load_class(f"{EXAMPLES}:GruNet")(hidden=8, layers=1).state_dict(), tmp_path / "w.pt")
    (tmp_path / "args.yaml").write_text("hidden: 8\nlayers: 1\n")
    export_user_module(f"{EXAMPLES}:GruNet", tmp_path / "w.pt", root / "onnx", tmp_path / "args.yaml", chunks=(1,))
    for item in (root / "onnx-checkpoint").iterdir():  # the checkpoint where bench looks: beside onnx/
        shutil.copy(item, root / item.name)
    result = bench_models(tmp_path / "models", calls=200, progress=lambda _: None)
    variants = result["models"]["gru"]["variants"]
    assert variants["onnx_float_T1"]["p50_us"] > 0 and variants["pytorch_eager_T1"]["p50_us"] > 0
    assert result["session_options_p50_us"] == {}


def test_bench_names_what_a_directory_ships_not_its_checkpoints_family(tmp_path):
    """A directory that ships a classical pipeline through an identity step is that, not "ugdn"."""
    from imuedge.export.step_bench import bench_models
    from imuedge.live_bench import format_bench

    shutil.copytree(REPO / "models" / "ugdn_tumvi", tmp_path / "models" / "ugdn_tumvi")
    result = bench_models(tmp_path / "models", calls=200, progress=lambda _: None)
    row = result["models"]["ugdn_tumvi"]
    assert row["model_kind"] == "gyro_calibration" and row["checkpoint_kind"] == "ugdn"
    assert row["ships"].startswith("`raw`: an identity step")
    text = format_bench({"machine": "here", **result, "runtime": {}})
    assert "ugdn_tumvi: ships `raw`: an identity step" in text and "(gyro_calibration step," in text
