# Quadrotor profile: MAVLink 2 HIGHRES_IMU at 500 Hz in, corrected HIGHRES_IMU + ATTITUDE_QUATERNION (+ LOCAL_POSITION_NED
# with a DPI-LSTM model) out. Without hardware: `imuedge sim stream --preset uav --transport serial --link /tmp/imuedge-mavlink`.
model: models/dpi_lstm_stateful_sim_uav/onnx
source:
  transport: mavlink
  mavlink:
    device: /tmp/imuedge-mavlink  # on the vehicle: the flight controller's TELEM port, e.g. /dev/ttyAMA0
    baud: 921600
    imu_id: 0                     # HIGHRES_IMU.id of our IMU; another id on the link is another IMU, never taken
estimator:
  precision: auto               # the manifest's measured choice; or float, int8
  rest_calibration: model
  attitude: {filter: mahony}  # the accelerometer bounds inclination; runs on the aarch64 install (no vqf needed)
log:
  recording: out/runtime_uav.imurec.npz
stale_after_s: 0.02
