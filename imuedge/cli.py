"""The ``imuedge`` command. Each subcommand imports its stage lazily, so ``imuedge --help`` is instant
and the vehicle install never loads training code."""

from __future__ import annotations

import argparse
import json
import sys
import time

from imuedge.errors import ImuedgeError


def _cmd_baselines(args: argparse.Namespace) -> int:
    from imuedge.train.baselines.evaluate import evaluate_baselines, mean_over_recordings
    from imuedge.train.baselines.report import format_report
    from imuedge.train.datasets.load import find_recordings
    from imuedge.train.datasets.resample import resample_recording

    started = time.perf_counter()
    results = []
    for path, reader in find_recordings(args.data):
        recording = reader(path)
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


def _cmd_sim_allan(args: argparse.Namespace) -> int:
    from imuedge.firmware_sim.allan_check import format_allan_check, static_allan_check

    print(format_allan_check(static_allan_check(args.imu, args.hours, args.seed)))
    return 0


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


def _cmd_eval(args: argparse.Namespace) -> int:
    from imuedge.train.evaluate_models import evaluate_models

    report = evaluate_models(args.model, args.data, split=args.split, plots_dir=args.plots)
    if args.json:
        json.dump(report["data"], sys.stdout, indent=1, allow_nan=True)
        print()
    else:
        print(report["text"])
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from imuedge.export.export_model_dir import export_model_dir

    body = export_model_dir(args.model, args.out, tuple(args.chunks))
    print(f"exported {body['model_kind']} -> {args.out}: {', '.join(body['files'])} + manifest.json")
    return 0


def _cmd_quantize(args: argparse.Namespace) -> int:
    from imuedge.export.quantize import quantize_model_dir

    added = quantize_model_dir(args.model, args.calibration_data, args.test_data or args.calibration_data,
                               args.calibration_frames, args.test_frames)
    for name, entry in added.items():
        p = entry["parity_vs_float"]
        errors = ", ".join(f"{n} max {e['max_abs']:.2e} rms {e['rms']:.2e}" for n, e in p["outputs"].items())
        print(f"wrote {name} ({entry['size_ratio_vs_float']:.0%} of {entry['quantized_from']}); "
              f"vs float over {p['frames']:,} frames: {errors}")
    return 0


def _cmd_parity(args: argparse.Namespace) -> int:
    import json

    from imuedge.export.parity import format_parity_report, parity_report

    def progress(name, frames):
        print(f"  {name}: {frames:,} frames", file=sys.stderr, flush=True)

    result = parity_report(args.model, args.data, args.split, args.max_frames, progress)
    print(json.dumps(result, indent=1) if args.json else format_parity_report(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imuedge", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("baselines", help="classical orientation/position baselines on recordings")
    p.add_argument("--data", required=True, help="BROAD / TUM-VI / EuRoC folder, folder of .imurec.npz, or one file")
    p.add_argument("--rate-hz", type=float, default=None, help="resample (anti-aliased) to this rate first")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=_cmd_baselines)

    p = sub.add_parser("train", help="train a model from a YAML config (configs/*.yaml)")
    p.add_argument("--config", required=True)
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a config value (repeatable), e.g. --set model.dual_branch=false")
    p.add_argument("--out", default=None, help="model directory (default: the config's out)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("eval", help="the seed papers' tables: trained models beside the classical baselines")
    p.add_argument("--model", action="append", required=True, help="model directory (repeatable)")
    p.add_argument("--data", required=True, help="recordings folder (the models' test split is used)")
    p.add_argument("--split", choices=["test", "train", "all"], default="test")
    p.add_argument("--plots", default=None, help="write PNG plots into this folder")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("export", help="checkpoint -> streaming ONNX model directory with manifest.json")
    p.add_argument("--model", required=True, help="model directory written by `imuedge train`")
    p.add_argument("--out", required=True)
    p.add_argument("--chunks", type=int, nargs="+", default=[1, 10], help="frames per step to export (default: 1 10)")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("quantize", help="add an int8 twin of every streaming step (static QDQ Conv, dynamic LSTM)")
    p.add_argument("--model", required=True, help="model directory written by `imuedge export`")
    p.add_argument("--calibration-data", required=True, help="recordings streamed through the float model to calibrate")
    p.add_argument("--test-data", default=None, help="recordings for the parity figures (default: the calibration data)")
    p.add_argument("--calibration-frames", type=int, default=20_000)
    p.add_argument("--test-frames", type=int, default=20_000)
    p.set_defaults(func=_cmd_quantize)

    p = sub.add_parser("parity", help="exported ONNX (float, int8, streaming, sequence) against the PyTorch model")
    p.add_argument("--model", required=True, help="model directory written by `imuedge export` (and quantize)")
    p.add_argument("--data", required=True, help="recordings folder (the source checkpoint's test split is used)")
    p.add_argument("--split", choices=["test", "train", "all"], default="test")
    p.add_argument("--max-frames", type=int, default=None, help="per recording (default: whole recordings)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_parity)

    sim = sub.add_parser("sim", help="the simulated IMU/DVL firmware").add_subparsers(dest="sim_command", required=True)
    p = sim.add_parser("generate", help="write simulated recordings with all truth, and split.json")
    p.add_argument("--preset", choices=["auv", "uav"], required=True)
    p.add_argument("--sequences", type=int, default=None, help="default: 33 for auv (the UGDN-like set), 12 for uav")
    p.add_argument("--test-sequences", type=int, default=None, help="held out for test (default: 9 auv, 3 uav)")
    p.add_argument("--minutes", type=float, default=None, help="per sequence (default: 10 auv, 3 uav)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_cmd_sim_generate)
    p = sim.add_parser("allan", help="static run of an IMU preset: Allan deviation measured against the model")
    p.add_argument("--imu", default="mems_100hz", help="mems_100hz, mpu9250_500hz or fog_sins_100hz")
    p.add_argument("--hours", type=float, default=6.0)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_sim_allan)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ImuedgeError as exc:
        print(f"imuedge {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
