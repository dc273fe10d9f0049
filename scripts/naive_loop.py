"""The loop a robotics engineer would write first, for ``imuedge bench`` to set beside ``imuedge run``: stock
python-can slcan, cantools decode and encode from ``imuedge.dbc`` (or, with ``--transport mavlink``, pymavlink's
``mavutil`` connection, ``recv_match`` and ``highres_imu_send``), onnxruntime ``session.run`` with a feed dict
and the state rebound from its results, one output message (IMUEDGE_RATE, or HIGHRES_IMU id 1) per sample. No
sequencing, no fault handling, no health, no logs, no rest calibration: what the model and the bus cost with
nothing else.

Prints one JSON line on exit (after ``--idle-exit-s`` without a frame): samples, and the loop's CPU from the first
frame to the end as a share of one core (the figure ``imuedge run`` reports as ``loop_cpu_percent_of_one_core``).

Usage: python scripts/naive_loop.py --channel /path/to/slcan/pty --model models/NAME/onnx [--idle-exit-s 3]
       python scripts/naive_loop.py --transport mavlink --channel /path/to/serial/pty --model models/NAME/onnx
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


def can_loop(args) -> tuple[int, tuple[float, float] | None]:
    """IMU_GYRO + IMU_ACCEL in over slcan, IMUEDGE_RATE out."""
    db = cantools.database.load_file(str(DBC))
    gyro_msg, accel_msg, rate_msg = (db.get_message_by_name(n) for n in ("IMU_GYRO", "IMU_ACCEL", "IMUEDGE_RATE"))
    session, state, outputs = _session(args.model)
    state_names = list(state)
    bus = can.Bus(interface="slcan", channel=args.channel, tty_baudrate=3_000_000, sleep_after_open=0)
    gyro, samples, started = None, 0, None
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
            if msg.arbitration_id == gyro_msg.frame_id:
                gyro = gyro_msg.decode(msg.data)
            elif msg.arbitration_id == accel_msg.frame_id and gyro is not None:
                accel = accel_msg.decode(msg.data)
                rate = _step(session, state, state_names, len(outputs), (gyro["gyr_x"], gyro["gyr_y"], gyro["gyr_z"]),
                             (accel["acc_x"], accel["acc_y"], accel["acc_z"]))
                data = rate_msg.encode({"counter": gyro["counter"], "gyr_x": rate[0], "gyr_y": rate[1], "gyr_z": rate[2]})
                bus.send(can.Message(arbitration_id=rate_msg.frame_id, data=data, is_extended_id=False))
                samples += 1
                gyro = None
    finally:
        with contextlib.suppress(can.CanError):
            bus.shutdown()
    return samples, started


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--channel", required=True)
    parser.add_argument("--model", required=True, type=Path)
    parser.add_argument("--transport", choices=("can", "mavlink"), default="can")
    parser.add_argument("--idle-exit-s", type=float, default=3.0)
    args = parser.parse_args()
    # stdout is the JSON line the bench reads: pymavlink's own prints ("Device … is dead" once the node has closed
    # the port) go to stderr
    with contextlib.redirect_stdout(sys.stderr):
        samples, started = mavlink_loop(args) if args.transport == "mavlink" else can_loop(args)
    wall_s, cpu_s = (time.monotonic() - started[0], time.process_time() - started[1]) if started else (0.0, 0.0)
    print(json.dumps({"samples": samples, "loop_wall_s": wall_s, "loop_cpu_s": cpu_s,
                      "loop_cpu_percent_of_one_core": 100.0 * cpu_s / wall_s if wall_s else None}))


if __name__ == "__main__":
    main()
