# UGDN on the simulator's UGDN-like AUV set (100 Hz MEMS IMU, 33 x 10 min, split.json holds out 9),
# made by: imuedge sim generate --preset auv --seed 0 --out data/sim_auv. Input: gyro minus the rest bias at the dock.
task: gyro
name: ugdn_sim_auv
seed: 0
threads: 2
out: models/ugdn_sim_auv
data:
  path: data/sim_auv
  validation: ["auv_022", "auv_023"]  # taken out of split.json's train: early stopping on their AOE
  rest_calibration: true
  rest_window_s: 15.0  # of the 20 s at the dock; 2 s instead gave a DVL APE of 14.44 m against 9.88 m (docs/results.md)
model:
  kind: ugdn
  dropout: 0.1
  correction_scale_rad_s: 0.05
loss:
  scales_frames: [16, 32]
  huber_delta_rad: 0.005
  loss_scale: 1.0e6
optim:
  steps: 750
  lr: 0.01
  weight_decay: 0.1
  restart_period_steps: 50
  min_lr: 1.0e-5
  batch_sequences: 8
  sequence_frames: 8192
augment:
  gyro_noise_std_rad_s: 1.0e-3
  acc_noise_std_m_s2: 1.0e-2
  gyro_bias_std_rad_s: 3.0e-4
  acc_bias_std_m_s2: 0.0
