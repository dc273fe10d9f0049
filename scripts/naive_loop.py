"""The loop a robotics engineer would write first, for ``imuedge bench`` to set beside ``imuedge run``: stock
python-can slcan, cantools decode and encode from ``imuedge.dbc`` (or, with ``--transport mavlink``, pymavlink's
``mavutil`` connection, ``recv_match`` and ``highres_imu_send``; with ``--transport j1939``, ARI + ACCS by their PGN
over the same slcan), onnxruntime ``session.run`` with a feed dict
and the state rebound from its results, one output message (IMUEDGE_RATE, or HIGHRES_IMU id 1) per sample. No
sequencing, no fault handling, no health, no logs, no rest calibration: what the model and the bus cost with
nothing else.

Prints one JSON line on exit (after ``--idle-exit-s`` without a frame): samples, and the loop's CPU from the first
frame to the end as a share of one core (the figure ``imuedge run`` reports as ``loop_cpu_percent_of_one_core``).

Usage: python scripts/naive_loop.py --channel /path/to/slcan/pty --model models/NAME/onnx [--idle-exit-s 3]
       python scripts/naive_loop.py --transport mavlink --channel /path/to/serial/pty --model models/NAME/onnx
       python scripts/naive_loop.py --transport j1939 --channel /path/to/slcan/pty --model models/NAME/onnx
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import can
import cantools
import cantools.j1939
import numpy as np
import onnxruntime as ort

DBC = Path(__file__).resolve().parents[1] / "core" / "protocol" / "imuedge.dbc"


def _session(model_dir: Path) -> tuple[ort.InferenceSession, dict[str, np.ndarray], list[str]]:
    manifest = json.loads((model_dir / "manifest.json").read_text())
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    session = ort.InferenceSession(str(model_dir / "model.onnx"), options, providers=["CPUExecutionProvider"])
    state = {f"{s['name']}_in": np.full(s["shape"], s["initial_value"], np.float32) for s in manifest["state"]}
    return session, state, list(manifest["outputs"])


def _step(session, state: dict, state_names: list[str], n_outputs: int, gyr, acc) -> list[float]:
    """One model step: the corrected rate (the state rebound from the results)."""
    result = session.run(None, {"imu": np.array([[[*gyr, *acc]]], np.float32), **state})
    state.update(zip(state_names, result[n_outputs:]))
    return np.clip(result[0][0, -1, :3], -52.0, 52.0).tolist()


def mavlink_loop(args) -> tuple[int, tuple[float, float] | None]:
    """HIGHRES_IMU in (FRD, as the flight controller sends it), the corrected rate out as HIGHRES_IMU id 1."""
    import serial
    from pymavlink import mavutil

    session, state, outputs = _session(args.model)
    state_names = list(state)
    link = mavutil.mavlink_connection(args.channel, baud=921600, source_system=1, source_component=191)
    link.mav.heartbeat_send(18, 8, 0, 0, 4)  # the node waits to hear the companion computer
    samples, started = 0, None
    while True:
        try:
            msg = link.recv_match(type="HIGHRES_IMU", blocking=True, timeout=args.idle_exit_s)
        except serial.SerialException:  # the port hung up: the node has ended
            break
        if msg is None:
            break
        if msg.id != 0:
            continue
        if started is None:
            started = (time.monotonic(), time.process_time())
        rate = _step(session, state, state_names, len(outputs), (msg.xgyro, -msg.ygyro, -msg.zgyro),
                     (msg.xacc, -msg.yacc, -msg.zacc))
        link.mav.highres_imu_send(msg.time_usec, msg.xacc, msg.yacc, msg.zacc, rate[0], -rate[1], -rate[2],
                                  0, 0, 0, 0, 0, 0, 0, 0x3F, id=1)
        samples += 1
    link.close()
    return samples, started


def _slcan_loop(args, on_frame) -> tuple[int, tuple[float, float] | None]:
    """Stock python-can slcan: each frame to ``on_frame``, which returns the output message it completes (or None)."""
    bus = can.Bus(interface="slcan", channel=args.channel, tty_baudrate=3_000_000, sleep_after_open=0)
    samples, started = 0, None
    try:
        while True:
            try:
                msg = bus.recv(timeout=args.idle_exit_s)
            except can.CanOperationError:  # the adapter went away: the node has ended
                break
            if msg is None:
                break
            if started is None:
                started = (time.monotonic(), time.process_time())
            out = on_frame(msg, samples)
            if out is not None:
                bus.send(out)
                samples += 1
    finally:
        with contextlib.suppress(can.CanError):
            bus.shutdown()
    return samples, started


def can_loop(args) -> tuple[int, tuple[float, float] | None]:
    """IMU_GYRO + IMU_ACCEL in over slcan, IMUEDGE_RATE out."""
    db = cantools.database.load_file(str(DBC))
    gyro_msg, accel_msg, rate_msg = (db.get_message_by_name(n) for n in ("IMU_GYRO", "IMU_ACCEL", "IMUEDGE_RATE"))
    session, state, outputs = _session(args.model)
    state_names = list(state)
    pending = {}

    def on_frame(msg, _samples):
        if msg.arbitration_id == gyro_msg.frame_id:
            pending["gyro"] = gyro_msg.decode(msg.data)
        elif msg.arbitration_id == accel_msg.frame_id and "gyro" in pending:
            gyro, accel = pending.pop("gyro"), accel_msg.decode(msg.data)
            rate = _step(session, state, state_names, len(outputs), (gyro["gyr_x"], gyro["gyr_y"], gyro["gyr_z"]),
                         (accel["acc_x"], accel["acc_y"], accel["acc_z"]))
            data = rate_msg.encode({"counter": gyro["counter"], "gyr_x": rate[0], "gyr_y": rate[1], "gyr_z": rate[2]})
            return can.Message(arbitration_id=rate_msg.frame_id, data=data, is_extended_id=False)
        return None
    return _slcan_loop(args, on_frame)


def j1939_loop(args) -> tuple[int, tuple[float, float] | None]:
    """J1939 ARI + ACCS in over slcan (any source address, matched by PGN), IMUEDGE_RATE out."""
    db = cantools.database.load_file(str(DBC))
    ari_msg, accs_msg, rate_msg = (db.get_message_by_name(n) for n in ("J1939_ARI", "J1939_ACCS", "IMUEDGE_RATE"))
    pgn_ari, pgn_accs = (cantools.j1939.pgn_from_frame_id(m.frame_id & 0x1FFFFFFF) for m in (ari_msg, accs_msg))
    session, state, outputs = _session(args.model)
    state_names = list(state)
    pending = {}

    def on_frame(msg, samples):
        if not msg.is_extended_id:
            return None
        pgn = cantools.j1939.pgn_from_frame_id(msg.arbitration_id)
        if pgn == pgn_ari:
            pending["ari"] = ari_msg.decode(msg.data)
        elif pgn == pgn_accs and "ari" in pending:
            ari, accs = pending.pop("ari"), accs_msg.decode(msg.data)
            gyr = np.deg2rad([ari["roll_rate"], ari["pitch_rate"], ari["yaw_rate"]]).tolist()
            rate = _step(session, state, state_names, len(outputs), gyr,
                         (accs["longitudinal_acc"], accs["lateral_acc"], accs["vertical_acc"]))
            data = rate_msg.encode({"counter": samples % 16, "gyr_x": rate[0], "gyr_y": rate[1], "gyr_z": rate[2]})
            return can.Message(arbitration_id=rate_msg.frame_id, data=data, is_extended_id=False)
        return None
    return _slcan_loop(args, on_frame)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--channel", required=True)
    parser.add_argument("--model", required=True, type=Path)
    parser.add_argument("--transport", choices=("can", "j1939", "mavlink"), default="can")
    parser.add_argument("--idle-exit-s", type=float, default=3.0)
    args = parser.parse_args()
    # stdout is the JSON line the bench reads: pymavlink's own prints ("Device … is dead" once the node has closed
    # the port) go to stderr
    with contextlib.redirect_stdout(sys.stderr):
        samples, started = {"mavlink": mavlink_loop, "j1939": j1939_loop, "can": can_loop}[args.transport](args)
    wall_s, cpu_s = (time.monotonic() - started[0], time.process_time() - started[1]) if started else (0.0, 0.0)
    print(json.dumps({"samples": samples, "loop_wall_s": wall_s, "loop_cpu_s": cpu_s,
                      "loop_cpu_percent_of_one_core": 100.0 * cpu_s / wall_s if wall_s else None}))


if __name__ == "__main__":
    main()
