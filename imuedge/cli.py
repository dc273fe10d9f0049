"""The ``imuedge`` command: each subcommand's options declared beside its handler. Handlers import their stage
when they run, so ``imuedge --help`` is instant and the vehicle install never loads training code."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from imuedge.core.errors import ConfigError, DataError, ImuedgeError, ModelError
from imuedge.core.progress import set_enabled as set_progress

DESCRIPTION = """imuedge: gyro-denoising and pose networks for MEMS IMUs, from PyTorch to the vehicle computer.
Train on your recordings, choose what ships by cross-validation, export streaming ONNX (float and
int8, with parity against PyTorch), and run it on the vehicle over CAN or MAVLink with onnxruntime alone."""

COMMON_FLOWS = """common flows:
  see it work          imuedge demo --out out/demo
  train and choose     imuedge train --config C.yaml;  imuedge cv --config C.yaml --out out/cv
  compare settings     imuedge sweep --config C.yaml --grid optim.lr=1e-3,3e-3 --out out/sweep [--backend ray]
  ship a model         imuedge export --model M --cv out/cv/cv.json --out M/onnx;  imuedge quantize --model M/onnx ...
  deploy               imuedge bundle --model M/onnx --config configs/runtime_*.yaml --platform aarch64 --out x.tar.gz
  on the vehicle       imuedge verify --model DIR;  imuedge run --config runtime.yaml
  logs                 imuedge convert LOG --out run.mcap;  imuedge recover RUN.imurec.journal
  rehearse             imuedge sim stream --preset auv --interface slcan-pty --faults drop=0.01

'imuedge COMMAND --help' gives each command's options."""


def _number(kind, low: float, strictly: bool):
    """An argparse type: ``kind`` (int or float), finite, > low (≥ low unless ``strictly``); a clear error otherwise."""
    import math

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not math.isfinite(value) or not (value > low if strictly else value >= low):
            raise argparse.ArgumentTypeError(f"{text!r}: expected a finite number {'>' if strictly else '≥'} {low:g}")
        return value
    return parse


POSITIVE_INT, POSITIVE, NON_NEGATIVE, NON_NEGATIVE_INT = (_number(int, 0, True), _number(float, 0, True),
                                                          _number(float, 0, False), _number(int, 0, False))


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("imuedge")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed)"


def _presets(text: str) -> tuple[str, ...]:
    """An argparse type: a comma-separated list of runtime presets."""
    names = tuple(text.split(","))
    if not names or any(n not in ("auv", "uav") for n in names) or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"{text!r}: expected auv, uav or both, comma-separated")
    return names




def _add_sensor_limits(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gyro-limit-rad-s", type=POSITIVE, default=None,
                   help="the gyro's full scale (35 for 2,000 °/s): a recording beyond it is refused (default: 70, any IMU)")
    p.add_argument("--accel-limit-m-s2", type=POSITIVE, default=None,
                   help="the accelerometer's full scale (157 for 16 g): beyond it is refused (default: 1600, any IMU)")


def _sensor_limits(args: argparse.Namespace):
    from imuedge.core.sensor_limits import WIDEST_IMU, SensorLimits

    if args.gyro_limit_rad_s is None and args.accel_limit_m_s2 is None:
        return None
    return SensorLimits(args.gyro_limit_rad_s or WIDEST_IMU.gyro_rad_s, args.accel_limit_m_s2 or WIDEST_IMU.accel_m_s2)


def _bench_variants(text: str) -> dict[str, tuple[str, ...]]:
    from imuedge.live_bench import VARIANTS

    out = {}
    for part in text.split(","):
        preset, _, names = part.partition("=")
        chosen = tuple(n for n in names.split("+") if n)
        if preset not in ("auv", "uav") or not chosen or any(n not in VARIANTS for n in chosen):
            raise argparse.ArgumentTypeError(f"{part!r}: expected PRESET=V1+V2 with PRESET auv or uav and V from {list(VARIANTS)}")
        out[preset] = chosen
    return out


def _declare_baselines(subcommands) -> None:
    p = subcommands.add_parser("baselines", help="classical orientation/position baselines on recordings")
    p.add_argument("--data", required=True, help="BROAD / TUM-VI / EuRoC folder, folder of .imurec.npz, or one file")
    p.add_argument("--rate-hz", type=POSITIVE, default=None, help="resample (anti-aliased) to this rate first")
    _add_sensor_limits(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_baselines)


def _cmd_baselines(args: argparse.Namespace) -> int:
    from imuedge.train.datasets.load import find_recordings, read_within_limits
    from imuedge.train.datasets.resample import resample_recording
    from imuedge.train.evaluation.classical_baselines import evaluate_baselines, mean_over_recordings
    from imuedge.train.evaluation.classical_report import format_report

    started = time.perf_counter()
    results = []
    limits = _sensor_limits(args)
    for path, reader in find_recordings(args.data):
        recording = read_within_limits(path, reader, limits)
        if args.rate_hz:
            recording = resample_recording(recording, args.rate_hz)
        results.append(evaluate_baselines(recording))
        print(f"[{len(results)}] {recording.name}: done", file=sys.stderr, flush=True)
    means = {group: mean_over_recordings(results, group) for group in ("attitude", "position")}
    elapsed_s = time.perf_counter() - started
    if args.json:
        json.dump({"data": str(args.data), "rate_hz": args.rate_hz, "recordings": results, "mean": means,
                   "elapsed_s": elapsed_s}, sys.stdout, indent=1, allow_nan=True)
        print()
    else:
        print(format_report(results, means))
        print(f"{len(results)} recordings in {elapsed_s:.1f} s")
    return 0


def _declare_sim_generate(subcommands) -> None:
    p = subcommands.add_parser("generate", help="write simulated recordings with all truth, and split.json")
    p.add_argument("--preset", choices=["auv", "uav"], required=True)
    p.add_argument("--sequences", type=POSITIVE_INT, default=None, help="default: 33 for auv (the UGDN-like set), 12 for uav")
    p.add_argument("--test-sequences", type=NON_NEGATIVE_INT, default=None, help="held out for test (default: 9 auv, 3 uav)")
    p.add_argument("--minutes", type=POSITIVE, default=None, help="per sequence (default: 10 auv, 3 uav)")
    p.add_argument("--seed", type=NON_NEGATIVE_INT, default=0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_cmd_sim_generate)


def _cmd_sim_generate(args: argparse.Namespace) -> int:
    from imuedge.firmware_sim.generate import generate_dataset
    from imuedge.firmware_sim.scenarios import scenario

    sc = scenario(args.preset)
    sequences = args.sequences or sc.default_sequences
    minutes = args.minutes or sc.default_minutes

    def progress(done, total, name):
        print(f"[{done}/{total}] {name}", file=sys.stderr, flush=True)

    split = generate_dataset(args.preset, sequences, minutes, args.seed, args.out, args.test_sequences, progress)
    print(f"wrote {sequences} x {minutes:g} min of {args.preset} to {args.out} "
          f"({len(split['train'])} train, {len(split['test'])} test; split.json)")
    return 0


def _declare_sim_allan(subcommands) -> None:
    p = subcommands.add_parser("allan", help="static run of an IMU preset: Allan deviation measured against the model")
    p.add_argument("--imu", default="mems_100hz", help="mems_100hz, mpu9250_500hz or fog_sins_100hz")
    p.add_argument("--hours", type=POSITIVE, default=6.0)
    p.add_argument("--seed", type=NON_NEGATIVE_INT, default=0)
    p.set_defaults(func=_cmd_sim_allan)


def _cmd_sim_allan(args: argparse.Namespace) -> int:
    from imuedge.firmware_sim.allan_check import format_allan_check, static_allan_check

    print(format_allan_check(static_allan_check(args.imu, args.hours, args.seed)))
    return 0


def _add_cv_arguments(p) -> None:
    """What ``imuedge cv`` and ``imuedge sweep`` share: the folds, the seeds, the output, where the tasks run."""
    p.add_argument("--config", required=True)
    p.add_argument("--folds", default="bias-clusters", choices=["bias-clusters", "recordings"],
                   help="bias-clusters: BROAD's power-ups (start-up rest bias); recordings: one recording each (TUM-VI rooms)")
    p.add_argument("--seeds", type=NON_NEGATIVE_INT, nargs="+", default=[0, 1, 2])
    p.add_argument("--max-folds", type=POSITIVE_INT, default=None, help="only the first N folds (smoke runs)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a config value (repeatable)")
    p.add_argument("--out", required=True, help="folder for the task results and models (a rerun resumes there; "
                   "with --backend ray a folder every node sees, as the data path)")
    p.add_argument("--backend", default="local", choices=["local", "ray"],
                   help="local: this process or worker processes here; ray: tasks on a Ray cluster (pip install \".[cluster]\")")
    p.add_argument("--workers", type=POSITIVE_INT, default=1,
                   help="tasks run at once on this machine (local: worker processes; ray without --address: the CPUs of "
                        "the Ray instance started for the run)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="with --backend ray: a running cluster's address (HOST:PORT, or auto for one started here with "
                        "`ray start --head`)")
    p.add_argument("--threads-per-task", type=POSITIVE_INT, default=1,
                   help="training threads of each task (default 1: the same results whatever runs them)")
    p.add_argument("--json", action="store_true")


def _execution(args: argparse.Namespace):
    from imuedge.train.cross_validation import Execution

    return Execution(args.backend, args.workers, args.address, args.threads_per_task)


def _declare_cv(subcommands) -> None:
    p = subcommands.add_parser("cv", help="cross-validate a gyro training config: leave one bias cluster / recording out")
    _add_cv_arguments(p)
    p.add_argument("--classical-only", action="store_true",
                   help="only the pipelines that need no training (rest calibration, VQF 6D/9D, …), on the same folds: "
                        "minutes, not hours; export --cv ships from it as the identity form")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_cv)


def _cmd_cv(args: argparse.Namespace) -> int:
    from imuedge.train.cross_validation import classical_cross_validation, cross_validate, format_cv, make_folds
    from imuedge.train.run import resolve_config

    execution = _execution(args)  # a backend that cannot run is refused before the recordings are read
    cfg = resolve_config(args.config, args.set or [])
    if cfg.task != "gyro":
        raise ConfigError(f"{args.config}: imuedge cv runs gyro-model configs (task: gyro), got task {cfg.task!r}")
    folds = make_folds(args.folds, cfg.data.path, cfg.data.rest_window_s)
    if args.max_folds:
        folds = folds[: args.max_folds]
    progress = lambda t: print(t, file=sys.stderr, flush=True)  # noqa: E731
    if args.classical_only:
        result = classical_cross_validation(cfg, folds, args.out, progress)
    else:
        result = cross_validate(cfg, folds, args.seeds, args.out, progress=progress, execution=execution)
    print(json.dumps(result, indent=1) if args.json else format_cv(result))
    return 0


def _declare_sweep(subcommands) -> None:
    p = subcommands.add_parser("sweep", help="compare training settings (a grid or a random draw of it), each by the "
                                             "same cross-validation as imuedge cv; best first")
    _add_cv_arguments(p)
    p.add_argument("--grid", action="append", required=True, metavar="SECTION.KEY=V1,V2",
                   help="values of one setting (repeatable: every combination)")
    p.add_argument("--samples", type=POSITIVE_INT, default=None, help="random search: this many combinations of the grid")
    p.add_argument("--sample-seed", type=NON_NEGATIVE_INT, default=0)
    p.add_argument("--rank-by", default=None, metavar="PIPELINE",
                   help="the row that orders the settings (default: each setting's best model row, e.g. model+vqf)")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from imuedge.train.sweep import format_sweep, parse_grid, sweep

    grid, execution = parse_grid(args.grid), _execution(args)
    result = sweep(args.config, args.set or [], grid, args.folds, args.seeds, args.out, execution,
                   max_folds=args.max_folds, samples=args.samples, sample_seed=args.sample_seed, rank_by=args.rank_by,
                   progress=lambda t: print(t, file=sys.stderr, flush=True))
    print(json.dumps(result, indent=1) if args.json else format_sweep(result))
    return 0


def _declare_train(subcommands) -> None:
    p = subcommands.add_parser("train", help="train a model from a YAML config (configs/*.yaml)")
    p.add_argument("--config", required=True)
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a config value (repeatable), e.g. --set model.dual_branch=false")
    p.add_argument("--out", default=None, help="model directory (default: the config's out)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train)


def _cmd_train(args: argparse.Namespace) -> int:
    from imuedge.train.run import train_from_config

    payload = train_from_config(args.config, args.set or [], args.out, progress=not args.no_progress)
    test = payload["metrics"]["test"]
    if "position" in test:  # DPI-LSTM: pose metrics
        shown = {"position_rmse_m": round(test["position"].get("rmse", float("nan")), 4),
                 "attitude_rmse_deg": round(test["attitude"].get("rmse", float("nan")), 4)}
    else:
        shown = {k: round(v, 4) for k, v in test.items() if isinstance(v, float)}
    print(f"trained {payload['config']['name']} in {payload['train_time_s']:.0f} s -> {payload['config']['out']}; test: {shown}")
    return 0


def _declare_eval(subcommands) -> None:
    p = subcommands.add_parser("eval", help="the seed papers' tables: trained models beside the classical baselines")
    p.add_argument("--model", action="extend", nargs="+", required=True,
                   help="model directories (several after one --model, or --model repeated)")
    p.add_argument("--data", required=True, help="recordings folder (the models' test split is used)")
    p.add_argument("--split", choices=["test", "train", "all"], default="test")
    p.add_argument("--plots", default=None, help="write PNG plots into this folder")
    p.add_argument("--mcap", default=None, help="write each recording with every method's attitude as MCAP into this folder")
    p.add_argument("--json", action="store_true")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_eval)


def _cmd_eval(args: argparse.Namespace) -> int:
    from imuedge.train.evaluate_trained_models import evaluate_models

    report = evaluate_models(args.model, args.data, split=args.split, plots_dir=args.plots, mcap_dir=args.mcap)
    if args.json:
        json.dump(report["data"], sys.stdout, indent=1, allow_nan=True)
        print()
    else:
        print(report["text"])
    return 0


def _declare_export(subcommands) -> None:
    p = subcommands.add_parser("export", help="checkpoint (or your own module and weights) -> streaming ONNX model "
                                              "directory with manifest.json")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--model", help="model directory written by `imuedge train`")
    source.add_argument("--module", metavar="PKG.MOD:CLASS", help="a model trained outside imuedge: its class "
                        "('pkg.module:Class' or 'file.py:Class'; docs/bring_your_own_model.md), with --weights")
    p.add_argument("--out", required=True)
    p.add_argument("--weights", metavar="W.pt", help="--module: its state dict (torch.save(model.state_dict(), W.pt))")
    p.add_argument("--args", metavar="ARGS.yaml", help="--module: the class's arguments (its defaults otherwise)")
    p.add_argument("--rate-hz", type=float, default=100.0, help="--module: the IMU rate it was trained at (default 100)")
    p.add_argument("--output", choices=["correction", "rates"], default="correction",
                   help="--module: what forward returns — a correction added to the gyro (default) or the rate itself")
    p.add_argument("--rest-calibration", action="store_true",
                   help="--module: it was trained on rest-calibrated gyro (start-up bias removed); off by default")
    p.add_argument("--rest-window-s", type=float, default=2.0, help="--module with --rest-calibration: the rest averaged")
    p.add_argument("--chunks", type=POSITIVE_INT, nargs="+", default=[1, 10], help="frames per step to export (default: 1 10)")
    p.add_argument("--allow-worse", action="store_true",
                   help="export even if the model's test metric is worse than the no-model baseline (recorded in the manifest)")
    p.add_argument("--cv", default=None, metavar="CV.json",
                   help="a cross-validation of this model's config (`imuedge cv`): ship what its margin gate chooses — "
                        "a learned pipeline that beats the best classical one by more than the noise, else that "
                        "classical one (the manifest says why)")
    p.add_argument("--cv-settings-differ", action="store_true",
                   help="with --cv: export although the cross-validation trained with other settings than the "
                        "checkpoint (recorded in the manifest)")
    p.add_argument("--form", choices=["model", "calibration", "diagonal", "identity"], default=None,
                   help="model: as trained; calibration: its learned calibration alone (network off); diagonal: that "
                        "calibration's per-axis scale alone; identity (with --cv): the rest-calibrated or raw gyro. "
                        "With --cv: the best row of this form")
    p.add_argument("--no-magnetometer", action="store_true",
                   help="with --cv: the vehicle has no magnetometer; choose among the pipelines without one (no vqf9d)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_export)


def _cmd_export(args: argparse.Namespace) -> int:
    from imuedge.export.export_model_dir import export_model_dir

    if args.module:
        from imuedge.export.module_export import export_user_module

        if not args.weights:
            raise ConfigError("--module needs --weights W.pt (its state dict)")
        if args.cv or args.form:
            raise ConfigError("--cv and --form choose among a checkpoint's pipelines; --module exports the module as it is")
        manifest = export_user_module(args.module, args.weights, args.out, args.args, args.rate_hz, args.output,
                                      args.rest_calibration, args.rest_window_s, tuple(args.chunks))
    else:
        if args.weights or args.args:
            raise ConfigError("--weights and --args go with --module (a --model directory carries its own)")
        if args.no_magnetometer and not args.cv:
            raise ConfigError("--no-magnetometer chooses among a cross-validation's pipelines: it goes with --cv")
        if args.cv_settings_differ and not args.cv:
            raise ConfigError("--cv-settings-differ goes with --cv")
        manifest = export_model_dir(args.model, args.out, tuple(args.chunks), args.allow_worse, args.form, args.cv,
                                    magnetometer=not args.no_magnetometer, cv_settings_differ=args.cv_settings_differ)
    print(f"exported {manifest.model_kind.value} -> {args.out}: {', '.join(manifest.files)} + manifest.json")
    g, p = manifest.deploy_gate, manifest.pipeline
    if p is not None:
        figure = f", cross-validated {p.chosen_by['metric']} {p.chosen_by['value']:.3f}" if p.chosen_by else ""
        sensors = f", sensors: {p.chosen_by['sensors']}" if p.chosen_by and p.chosen_by.get("sensors") else ""
        print(f"pipeline: {p.name} (attitude filter: {p.attitude_filter}{figure}{sensors})")
    if g.model_value is None:
        print("deploy gate: not judged (the checkpoint records no test metric; exported as given)")
    else:
        verdict = "passes" if g.passes else "FAILS (exported with --allow-worse)"
        print(f"deploy gate {verdict}: {g.reason or f'{g.metric} {g.model_value} vs {g.baseline} {g.baseline_value}'}")
    for warning in (manifest.learned or {}).get("warnings", []):
        print(f"warning: {warning}")
    return 0


def _declare_verify(subcommands) -> None:
    p = subcommands.add_parser("verify", help="on the vehicle: stream the model's golden vectors through every step file, "
                                      "check them against PyTorch's outputs, time each step (no torch needed)")
    p.add_argument("--model", required=True, help="model directory (as shipped, or unpacked from `imuedge bundle`)")
    p.add_argument("--save-outputs", default=None, metavar="FILE.npz", help="every file's outputs, to compare machines")
    p.add_argument("--max-frames", type=POSITIVE_INT, default=None,
                   help="only the first N golden frames (under emulation; default: all)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_verify)


def _cmd_verify(args: argparse.Namespace) -> int:
    from imuedge.runtime.verify_model import format_verify, verify_model

    try:
        report = verify_model(args.model, args.save_outputs, args.max_frames)
    except ModelError as exc:  # a file changed, missing or unreadable: the directory failed its check (exit 1)
        print(f"imuedge verify: FAILED: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(report, indent=1) if args.json else format_verify(report))
    return 0 if report["passed"] else 1


def _declare_bundle(subcommands) -> None:
    p = subcommands.add_parser("bundle", help="one archive that installs the runtime, a model and its config on a vehicle with no network")
    p.add_argument("--model", required=True, help="model directory (models/*/onnx)")
    p.add_argument("--config", required=True, help="runtime config (configs/runtime_*.yaml)")
    p.add_argument("--platform", choices=["aarch64", "x86_64"], default="aarch64")
    p.add_argument("--python", default="3.11", help="the vehicle's Python (major.minor), default 3.11 (Debian 12)")
    p.add_argument("--out", required=True, help="the archive (.tar.gz)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a config value for the vehicle (repeatable), e.g. source.can.channel=/dev/ttyACM0")
    p.add_argument("--keep-link", action="store_true",
                   help="keep a source device that is not under /dev (a simulator's pty, for a rehearsal)")
    p.set_defaults(func=_cmd_bundle)


def _cmd_bundle(args: argparse.Namespace) -> int:
    from imuedge.bundle import build_bundle

    result = build_bundle(args.model, args.config, args.platform, args.out, args.python, args.set, args.keep_link)
    print("the vehicle's config (runtime.yaml; @PREFIX@ is the install folder):")
    for change in result["rewritten"]:
        print(f"  {change}")
    print("".join(f"    {line}\n" for line in result["vehicle_config"].splitlines()), end="")
    print(f"wrote {result['out']}: {result['bytes'] / 1e6:.1f} MB, {len(result['wheels'])} wheels for {result['platform']} / "
          f"Python {result['python']}; per-sample path: {result['sample_path']}; on the vehicle: tar xzf {result['out']} && "
          "sudo imuedge-bundle/install.sh")
    return 0


def _declare_build_native(subcommands) -> None:
    p = subcommands.add_parser("build-native", help="compile the per-sample path's C library (runtime/native/sample_path.c) "
                                                    "for this machine or, with a cross compiler, for the vehicle's CPU")
    p.add_argument("--machine", choices=["aarch64", "x86_64"], default=None, help="the CPU to build for (default this one)")
    p.add_argument("--out", default=None, help="the library file (default: beside sample_path.c, where run looks)")
    p.set_defaults(func=_cmd_build_native)


def _cmd_build_native(args: argparse.Namespace) -> int:
    from imuedge.runtime.native.library import build_library

    out = build_library(args.out, args.machine)
    print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB)")
    return 0


def _declare_golden(subcommands) -> None:
    p = subcommands.add_parser("golden", help="add (or renew) a model directory's golden vectors (export does this itself)")
    p.add_argument("--model", required=True, help="model directory written by `imuedge export`")
    p.set_defaults(func=_cmd_golden)


def _cmd_golden(args: argparse.Namespace) -> int:
    from imuedge.export.golden_vectors import write_golden_vectors

    entry = write_golden_vectors(args.model)
    g = entry.golden
    print(f"wrote {args.model}/golden.npz: {g['frames']} frames ({g['source']}); int8 tolerances: "
          + (", ".join(f"{f} {max(t.values()):.2e}" for f, t in g["int8_max_abs"].items()) or "no int8 files"))
    return 0


def _declare_quantize(subcommands) -> None:
    p = subcommands.add_parser("quantize", help="add an int8 twin of every streaming step (static QDQ Conv, dynamic LSTM)")
    p.add_argument("--model", required=True, help="model directory written by `imuedge export`")
    p.add_argument("--calibration-data", required=True, help="recordings streamed through the float model to calibrate")
    p.add_argument("--test-data", default=None, help="recordings for the parity figures (default: the calibration data)")
    p.add_argument("--calibration-frames", type=POSITIVE_INT, default=20_000)
    p.add_argument("--test-frames", type=POSITIVE_INT, default=20_000)
    p.add_argument("--int8-tolerance-rad-s", type=float, default=None, metavar="BOUND",
                   help="the max |int8 − PyTorch float| every int8 step may have on the golden frames, which verify "
                        "holds it to (in the outputs' units; default 0.01 rad/s for rates, 5%% of the RMS otherwise)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_quantize)


def _cmd_quantize(args: argparse.Namespace) -> int:
    from imuedge.export.quantize import quantize_model_dir

    added = quantize_model_dir(args.model, args.calibration_data, args.test_data or args.calibration_data,
                               args.calibration_frames, args.test_frames, int8_tolerance=args.int8_tolerance_rad_s)
    for name, entry in added.items():
        p = entry.parity_vs_float
        errors = ", ".join(f"{n} max {e['max_abs']:.2e} rms {e['rms']:.2e}" for n, e in p["outputs"].items())
        print(f"wrote {name} ({entry.size_ratio_vs_float:.0%} of {entry.quantized_from}); "
              f"vs float over {p['frames']:,} frames: {errors}")
    return 0


def _declare_parity(subcommands) -> None:
    p = subcommands.add_parser("parity", help="exported ONNX (float, int8, streaming, sequence) against the PyTorch model")
    p.add_argument("--model", required=True, help="model directory written by `imuedge export` (and quantize)")
    p.add_argument("--data", required=True, help="recordings folder (the source checkpoint's test split is used)")
    p.add_argument("--split", choices=["test", "train", "all"], default="test")
    p.add_argument("--max-frames", type=POSITIVE_INT, default=None, help="per recording (default: whole recordings)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_parity)


def _cmd_parity(args: argparse.Namespace) -> int:
    import json

    from imuedge.export.parity import format_parity_report, parity_report

    def progress(name, frames):
        print(f"  {name}: {frames:,} frames", file=sys.stderr, flush=True)

    result = parity_report(args.model, args.data, args.split, args.max_frames, progress)
    print(json.dumps(result, indent=1) if args.json else format_parity_report(result))
    return 0


def _declare_run(subcommands) -> None:
    p = subcommands.add_parser("run", help="the vehicle runtime: read IMU frames from CAN or serial, emit corrected rates and poses")
    p.add_argument("--config", required=True, help="configs/runtime_*.yaml")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a config value (repeatable)")
    p.add_argument("--duration", type=POSITIVE, default=None, metavar="S", help="stop after S seconds (stop.duration_s)")
    p.add_argument("--until-source-ends", type=POSITIVE, nargs="?", const=2.0, default=None, metavar="S",
                   help="stop once the source has sent nothing for S seconds (default 2; stop.idle_exit_s): the end "
                   "of a replayed log or a rehearsal")
    p.add_argument("--json", action="store_true", help="print the whole run summary as JSON")
    p.set_defaults(func=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    import json
    import logging

    from imuedge.runtime.run_summary import format_run_summary
    from imuedge.runtime.runtime_config import load_runtime_config
    from imuedge.runtime.vehicle_loop import run_failures, run_vehicle_loop

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    overrides = list(args.set or [])
    if args.duration is not None:
        overrides.append(f"stop.duration_s={args.duration}")
    if args.until_source_ends is not None:
        overrides.append(f"stop.idle_exit_s={args.until_source_ends}")
    cfg = load_runtime_config(args.config, overrides)
    summary = run_vehicle_loop(cfg)
    print(json.dumps(summary, indent=1) if args.json else format_run_summary(summary, cfg.log.recording))
    failures = run_failures(summary)
    for failure in failures:
        print(f"imuedge run: {failure}", file=sys.stderr)
    return 1 if failures else 0


def _declare_replay(subcommands) -> None:
    p = subcommands.add_parser("replay", help="a recording through the vehicle runtime as fast as it goes, with the model "
                               "directory's own pipeline: what the vehicle would have computed")
    p.add_argument("--recording", required=True, help="an .imurec.npz (imuedge convert makes one of a log or dataset)")
    p.add_argument("--config", default=None, help="a runtime config (default: the runtime's defaults)")
    p.add_argument("--model", default=None, help="model directory (default: the config's)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a config value (repeatable)")
    p.add_argument("--out", default=None, help="the run's recording (.imurec.npz; default: the config's log.recording)")
    p.add_argument("--max-samples", type=POSITIVE_INT, default=None, help="only the recording's first samples")
    p.add_argument("--config-attitude", action="store_true",
                   help="the config's estimator.attitude, not the attitude stage the model directory ships")
    p.add_argument("--json", action="store_true", help="print the whole run summary as JSON")
    p.set_defaults(func=_cmd_replay)


def _cmd_replay(args: argparse.Namespace) -> int:
    import json
    import logging

    from imuedge.core.config import apply_overrides, from_dict
    from imuedge.replay import replay
    from imuedge.runtime.run_summary import format_run_summary
    from imuedge.runtime.runtime_config import RuntimeConfig, load_runtime_config
    from imuedge.runtime.vehicle_loop import run_failures

    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    overrides = list(args.set or [])
    if args.model:
        overrides.append(f"model={args.model}")
    if args.out:
        overrides.append(f"log.recording={args.out}")
    if args.config is None and not args.model:
        raise ConfigError("imuedge replay: --model or --config (which names the model)")
    cfg = (load_runtime_config(args.config, overrides) if args.config
           else from_dict(RuntimeConfig, apply_overrides({}, overrides), where="--model/--set"))
    summary = replay(cfg, args.recording, args.max_samples,
                     use_shipped_pipeline=not args.config_attitude)
    print(json.dumps(summary, indent=1) if args.json else format_run_summary(summary, cfg.log.recording))
    failures = run_failures(summary)
    for failure in failures:
        print(f"imuedge replay: {failure}", file=sys.stderr)
    return 1 if failures else 0


def _declare_soak(subcommands) -> None:
    p = subcommands.add_parser("soak", help="the 500 Hz loop over slcan for a long time with faults injected: RSS, counts, losses")
    p.add_argument("--model", default="models/dpi_lstm_stateful_sim_uav/onnx")
    p.add_argument("--preset", default="uav", choices=["auv", "uav"])
    p.add_argument("--minutes", type=POSITIVE, default=60.0, help="minutes of frames, in real time")
    p.add_argument("--faults", default=None, help="the node's --faults (default: a mix of every kind, see imuedge/soak.py)")
    p.add_argument("--log-disk-mb", type=POSITIVE_INT, default=8, help="size of the tmpfs the CAN log fills (root only)")
    p.add_argument("--work", default=None, help="keep the run's files here (default: a temporary directory)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_soak)


def _cmd_soak(args: argparse.Namespace) -> int:
    from imuedge.soak import DEFAULT_FAULTS, format_soak, run_soak

    result = run_soak(args.model, args.preset, args.minutes, args.faults or DEFAULT_FAULTS, args.work, args.log_disk_mb)
    print(json.dumps(result, indent=1) if args.json else format_soak(result))
    return 0


def _declare_convert(subcommands) -> None:
    p = subcommands.add_parser("convert", help="a recording (BROAD, TUM-VI, EuRoC, ROS 1/2 bag, PX4 ULog, ArduPilot "
                               "DataFlash, a CSV with a column map, a runtime log or CAN log) -> .imurec.npz or MCAP")
    p.add_argument("source", help="a recording file or folder, as --data takes")
    p.add_argument("--out", required=True, help="FILE.imurec.npz or FILE.mcap; a folder for a source of several recordings")
    p.add_argument("--to", choices=["imurec", "mcap"], help="default: from --out's suffix (a folder: imurec)")
    p.add_argument("--imu-topic", help="ROS bags: the sensor_msgs/Imu topic (default: the only one)")
    p.add_argument("--reference-topic", help="ROS bags: the reference pose topic ('' for none; default: the only one)")
    p.add_argument("--dvl-topic", help="ROS bags: a TwistStamped DVL velocity topic (default: the only one)")
    p.add_argument("--mag-topic", help="ROS bags: a sensor_msgs/MagneticField topic (default: the only one)")
    _add_sensor_limits(p)
    p.set_defaults(func=_cmd_convert)


def _cmd_convert(args: argparse.Namespace) -> int:
    from imuedge.convert import convert
    from imuedge.train.datasets.rosbag import BagTopics

    topics = None
    if args.imu_topic or args.reference_topic is not None or args.dvl_topic or args.mag_topic:
        topics = BagTopics(imu=args.imu_topic, reference=args.reference_topic, dvl=args.dvl_topic, mag=args.mag_topic)
    try:
        for name, path, what in convert(args.source, args.out, args.to, topics, _sensor_limits(args)):
            print(f"{name} -> {path}\n  {what}")
    except OSError as exc:
        raise DataError(f"--out {args.out}: cannot write it ({exc.strerror or exc})") from None
    return 0


def _declare_recover(subcommands) -> None:
    p = subcommands.add_parser("recover", help="the recording of a run that was killed: its journal -> .imurec.npz or MCAP")
    p.add_argument("journal", help="the *.imurec.journal a killed `imuedge run` left beside log.recording")
    p.add_argument("--out", help="FILE.imurec.npz, or FILE.mcap for the run's MCAP as log.mcap writes it "
                                 "(default: the journal's name with .imurec.npz)")
    p.set_defaults(func=_cmd_recover)


def _cmd_recover(args: argparse.Namespace) -> int:
    from imuedge.runtime.run_recorder import recover_from_journal, write_recording_from_journal

    meta = {"recovered_from": str(args.journal)}
    out = args.out or str(args.journal).removesuffix(".imurec.journal") + ".imurec.npz"
    try:
        if out.endswith(".mcap"):  # the MCAP a killed writer left is read up to its last chunk; this one is whole
            from imuedge.core.mcap_log import write_recording_mcap

            recording, readout, left_out = recover_from_journal(args.journal, meta)
            path, rows, rate_hz = write_recording_mcap(recording, out), recording.n_samples, recording.rate_hz
        else:  # one column at a time: a long run's journal recovers in the memory of a few columns
            from imuedge.core.recording_file import read_header

            path, rows, readout, left_out = write_recording_from_journal(args.journal, out, meta)
            rate_hz = read_header(path)["rate_hz"]  # the file's own header, not a second pass over the journal
    except OSError as exc:
        raise DataError(f"--out {out}: cannot write it ({exc.strerror or exc})") from None
    print(f"recovered {rows} samples ({rows / rate_hz:.1f} s) from {args.journal} -> {path}")
    if readout.stopped:
        print(f"imuedge recover: kept the {readout.rows} rows of the first {readout.chunks} whole chunks; stopped at "
              f"{readout.stopped}: {readout.bytes_left} bytes after them not kept", file=sys.stderr)
    if left_out.get("implausible_input"):
        print(f"imuedge recover: {left_out['implausible_input']} rows left out: their IMU input is non-finite or beyond "
              "what an IMU measures (damage, not samples)", file=sys.stderr)
    if left_out.get("out_of_order"):
        print(f"imuedge recover: {left_out['out_of_order']} rows left out: their sample_index is not a whole number "
              "after the row before it (backwards, repeated, or further ahead than any outage: damage, not samples)",
              file=sys.stderr)
    return 0


def _stream_recording_for(args: argparse.Namespace):
    if not args.replay:
        from imuedge.firmware_sim.node_ports import simulated_sequence

        return simulated_sequence(args.preset, args.minutes, args.seed)
    from imuedge.train.datasets.load import find_recordings  # any one recording the readers know

    found = find_recordings(args.replay)
    if len(found) != 1:
        raise DataError(f"--replay {args.replay}: holds {len(found)} recordings; give one")
    path, reader = found[0]
    return reader(path)


def _declare_sim_stream(subcommands) -> None:
    p = subcommands.add_parser("stream", help="play the IMU (and DVL) node over CAN or serial, with optional faults")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--preset", choices=["auv", "uav"], help="simulate a fresh sequence")
    source.add_argument("--replay", help="a recording to play (.imurec.npz, a ROS bag, a dataset file)")
    p.add_argument("--minutes", type=POSITIVE, default=2.0, help="length of a --preset sequence")
    p.add_argument("--seed", type=NON_NEGATIVE_INT, default=0)
    p.add_argument("--transport", choices=["can", "serial"], default="can")
    p.add_argument("--interface", default="slcan-pty",
                   help="slcan-pty (this node is the USB-CAN adapter on a pty) or a python-can interface (socketcan …)")
    p.add_argument("--channel", default="vcan0", help="python-can channel (not for slcan-pty)")
    p.add_argument("--link", default="/tmp/imuedge-link", help="path of the pty's symlink (slcan-pty, serial)")
    p.add_argument("--device", default=None, help="serial: a real port instead of a pty")
    p.add_argument("--baud", type=POSITIVE_INT, default=921600)
    p.add_argument("--protocol", choices=["imuedge", "j1939"], default="imuedge")
    p.add_argument("--speed", type=NON_NEGATIVE, default=1.0, help="1 = real time, 2 = twice as fast, 0 = as fast as the link takes")
    p.add_argument("--faults", default=None, help="e.g. drop=0.01,duplicate=0.005,silence_at_s=30,silence_s=1")
    p.add_argument("--wait-s", type=POSITIVE, default=60.0, help="slcan-pty: how long to wait for the host to open the link")
    p.add_argument("--linger-s", type=NON_NEGATIVE, default=0.5)
    p.set_defaults(func=_cmd_sim_stream)


def _cmd_sim_stream(args: argparse.Namespace) -> int:
    from imuedge.firmware_sim.faults import FaultConfig
    from imuedge.firmware_sim.node_ports import check_node_port, close_node_port, open_node_port
    from imuedge.firmware_sim.stream import stream_recording

    check_node_port(args.transport, args.interface)
    recording = _stream_recording_for(args)
    faults = FaultConfig.parse(args.faults)
    sink, port = open_node_port(args.transport, args.interface, args.channel, args.link, args.device, args.baud,
                                args.protocol, args.wait_s, say=lambda line: print(line, file=sys.stderr, flush=True))
    try:
        stats = stream_recording(recording, sink, args.speed, faults)
        print(f"imuedge sim stream: the end of {recording.name}: {stats.samples:,} samples, {stats.frames_sent:,} frames "
              f"in {stats.wall_s:.1f} s; closing the link in {args.linger_s:g} s", file=sys.stderr, flush=True)
    finally:
        time.sleep(args.linger_s)  # let the runtime drain what is in flight before the link goes away
        close_node_port(port)
    print(json.dumps({"recording": recording.name, "samples": stats.samples, "frames_sent": stats.frames_sent,
                      "wall_s": round(stats.wall_s, 3), "injected": stats.injected}))
    return 0


def _declare_demo(subcommands) -> None:
    p = subcommands.add_parser("demo", help="the whole pipeline in ~5 minutes: simulate, export, quantize, parity, "
                                           "stream over CAN, run, report")
    p.add_argument("--out", default="out/demo", help="report folder (report.md, plots, logs)")
    p.add_argument("--minutes", type=POSITIVE, default=3.0, help="length of each simulated dive (one is streamed in real time)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print report.json at the end instead of the summary lines")
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    from imuedge.demo import format_demo_summary, run_demo

    report = run_demo(args.out, args.minutes)
    print(json.dumps(report, indent=1, default=float) if args.json else format_demo_summary(report, args.out))
    return 0


def _declare_bench(subcommands) -> None:
    p = subcommands.add_parser("bench", help="step latency of every shipped model (eager, ONNX float/int8, floor) "
                                            "and the runtime end to end")
    p.add_argument("--models", default="models")
    p.add_argument("--calls", type=POSITIVE_INT, default=5000, help="timed steps per variant")
    p.add_argument("--runtime-minutes", type=NON_NEGATIVE, default=10.0, help="minutes of frames per runtime run (real time); 0 skips")
    p.add_argument("--skip-steps", action="store_true", help="only the runtime runs (each with the real-time options off and on)")
    p.add_argument("--markdown", action="store_true", help="print the README's tables")
    p.add_argument("--presets", type=_presets, default=("auv", "uav"), metavar="auv,uav", help="which runtime runs (default: both)")
    p.add_argument("--log-variants", action="store_true",
                   help="also run each preset with log.recording and with log.recording + log.mcap (what MCAP costs)")
    p.add_argument("--hog-variants", action="store_true",
                   help="also run each preset with a CPU hog on the loop's core, real-time options off and on")
    p.add_argument("--naive-loop", action="store_true",
                   help="also read the same node with scripts/naive_loop.py (python-can, cantools, session.run) for the CPU ratio")
    p.add_argument("--variants", type=_bench_variants, default=None, metavar="PRESET=V1+V2,...",
                   help="the runtime runs per preset, e.g. uav=plain+recording_mcap+cpu_hog+cpu_hog_realtime+naive_loop,"
                        "auv=plain+recording+naive_loop (variants: plain, realtime, recording, recording_mcap, cpu_hog, "
                        "cpu_hog_realtime, python_path, recording_mcap_python_path, all_logs (recording + MCAP + CAN log), "
                        "all_logs_python_path, naive_loop; the python_path ones "
                        "run the pure-Python per-sample path; each with mavlink_ in front, e.g. mavlink_plain, runs over "
                        "MAVLink 2 instead of slcan); overrides the three flags above")
    p.add_argument("--from-json", default=None, metavar="FILE",
                   help="format a result saved with --json (docs/bench_results.json) instead of measuring")
    p.add_argument("--auv-runtime-minutes", type=POSITIVE, default=None,
                   help="the 100 Hz runs' minutes of frames where they differ from --runtime-minutes")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args: argparse.Namespace) -> int:
    from imuedge.live_bench import format_bench, format_bench_markdown, run_bench, variant_names

    if args.from_json:
        try:
            result = json.loads(Path(args.from_json).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DataError(f"{args.from_json}: not a bench result ({type(exc).__name__}: {exc})") from None
        print(format_bench_markdown(result) if args.markdown else format_bench(result))
        return 0
    flags = variant_names(args.log_variants, args.hog_variants, args.naive_loop)
    variants = args.variants or {preset: flags for preset in args.presets}
    result = run_bench(args.models, args.calls, args.runtime_minutes, progress=lambda t: print(t, file=sys.stderr, flush=True),
                       steps=not args.skip_steps, presets=tuple(p for p in args.presets if p in variants), variants=variants,
                       auv_runtime_minutes=args.auv_runtime_minutes)
    print(json.dumps(result, indent=1) if args.json else format_bench_markdown(result) if args.markdown else format_bench(result))
    return 0



def _declare_report(subcommands) -> None:
    p = subcommands.add_parser("report", help="one HTML page of a vehicle run (its .imurec.npz or .mcap): rates, attitude "
                               "against a reference, health, latency, the model and config that ran")
    p.add_argument("run", help="the run's .imurec.npz or .mcap (imuedge run's log.recording / log.mcap, replay, recover)")
    p.add_argument("--reference", default=None,
                   help="a recording with the reference (any format imuedge reads: the replayed log, a logger's CSV, "
                   "a bag): the attitude sent is scored against it with imuedge eval's metrics")
    p.add_argument("--reference-offset-samples", type=int, default=0,
                   help="run sample_index s is reference sample s + this (default 0: the replayed log itself)")
    p.add_argument("--out", default=None, help="folder for report.html, its PNGs and report.json (default: RUN's name + "
                   "'.report' beside it)")
    p.add_argument("--json", action="store_true", help="print report.json's numbers instead of the summary lines")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=_cmd_report)


def _cmd_report(args: argparse.Namespace) -> int:
    from imuedge.run_report import format_summary, write_report

    run = Path(args.run)
    out = Path(args.out) if args.out else run.with_name(run.name.split(".")[0] + ".report")
    summary = write_report(run, out, args.reference, args.reference_offset_samples)
    print(json.dumps(summary, indent=1, allow_nan=True) if args.json else format_summary(summary, out))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imuedge", description=DESCRIPTION, epilog=COMMON_FLOWS,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"imuedge {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _declare_demo(sub)
    _declare_bench(sub)
    _declare_baselines(sub)
    _declare_train(sub)
    _declare_cv(sub)
    _declare_sweep(sub)
    _declare_eval(sub)
    _declare_export(sub)
    _declare_verify(sub)
    _declare_bundle(sub)
    _declare_build_native(sub)
    _declare_replay(sub)
    _declare_report(sub)
    _declare_golden(sub)
    _declare_quantize(sub)
    _declare_parity(sub)
    _declare_run(sub)
    _declare_soak(sub)
    _declare_recover(sub)
    _declare_convert(sub)
    sim = sub.add_parser("sim", help="the simulated IMU/DVL firmware").add_subparsers(dest="sim_command", required=True)
    _declare_sim_stream(sim)
    _declare_sim_generate(sim)
    _declare_sim_allan(sim)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    set_progress(not getattr(args, "no_progress", False))
    try:
        return args.func(args)
    except ImuedgeError as exc:
        print(f"imuedge {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file the command was told to read or write that the system refuses
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"imuedge {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
