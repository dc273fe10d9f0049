# An off-the-shelf SAE J1939 IMU (ARI PGN 61482 + ACCS PGN 61485) on socketcan. J1939 has no sample counter or clock:
# samples are sequenced by arrival. Set the axis order and signs from the sensor's datasheet (body frame x fwd, y left, z up).
# Note: J1939 rates are limited to ±250 °/s by the PGN definition.
model: models/ugdn_sim_auv/onnx
source:
  transport: can
  can:
    interface: socketcan
    channel: can0               # `ip link set can0 up type can bitrate 250000` first
    protocol: j1939
    j1939_gyro_axes: [roll_rate, pitch_rate, yaw_rate]
    j1939_gyro_signs: [1, 1, 1]
    j1939_accel_axes: [longitudinal_acc, lateral_acc, vertical_acc]
    j1939_accel_signs: [1, 1, 1]
log:
  can_log: out/runtime_j1939.asc
