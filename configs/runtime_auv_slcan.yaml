# AUV profile: UGDN at 100 Hz, IMU + DVL frames (protocol/imuedge.dbc) through a USB-CAN adapter speaking slcan.
# Try it without hardware: `imuedge sim stream --preset auv --interface slcan-pty --link /tmp/imuedge-slcan` in one
# shell, `imuedge run --config configs/runtime_auv_slcan.yaml` in another.
model: models/ugdn_sim_auv/onnx
source:
  transport: can
  can:
    interface: slcan            # on the vehicle: the adapter's port, e.g. /dev/ttyACM0
    channel: /tmp/imuedge-slcan
    bitrate: 1000000
    protocol: imuedge
    options: {sleep_after_open: 0, tty_baudrate: 3000000}
estimator:
  precision: auto               # the manifest's measured choice (precision_choice); or float, int8
  rest_calibration: model       # as the model was trained: 15 s at the dock
  attitude:
    filter: integrate           # integrate | mahony | vqf (vqf: workstation or a source build; no aarch64 wheel).
                                # On the simulated dives the open-loop attitude gives the better DVL track
                                # (UGDN open loop: DVL APE 9.88 m, docs/results.md); a filter bounds inclination.
outputs: {send: true, health_rate_hz: 10}
log:
  # every frame in and out through python-can's writer (replay: `python -m can.player out/runtime_auv.blf`); it
  # runs the pure-Python per-sample path (python-can's writer takes a message object per frame)
  # can_log: out/runtime_auv.blf
  recording: out/runtime_auv.imurec.npz
  mcap: out/runtime_auv.mcap  # open in Foxglove or PlotJuggler
stale_after_s: 0.1
sample_path: auto               # the compiled per-sample path where built and covering the source; or native, python
