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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imuedge", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("baselines", help="classical orientation/position baselines on recordings")
    p.add_argument("--data", required=True, help="BROAD / TUM-VI / EuRoC folder, folder of .imurec.npz, or one file")
    p.add_argument("--rate-hz", type=float, default=None, help="resample (anti-aliased) to this rate first")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=_cmd_baselines)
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
