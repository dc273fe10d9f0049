# DPI-LSTM (dual branch + physics losses, window form) on the simulator's racing-quadrotor set
# (500 Hz MPU-9250 model, 12 x 3 min, split.json holds out 3), made by:
#   imuedge sim generate --preset uav --seed 1 --out data/sim_uav
# Ablations by flags: --set model.dual_branch=false (LSTM / PI-LSTM), --set loss.physics=false
# (LSTM / D-LSTM), --set model.form=stateful (the streaming form, truncated BPTT), --set model.residual=false
# (the paper's form: increments regressed from scratch; 4x worse than Bias INS here, docs/results.md).
task: dpi
name: dpi_lstm_sim_uav
seed: 0
threads: 2
out: models/dpi_lstm_window_sim_uav
data:
  path: data/sim_uav
  rest_calibration: true
model:
  window_frames: 40
  hidden: 128
  layers: 2
  branch_hidden: 64
  dual_branch: true
  form: window
  residual: true                # correct the window's Bias-INS preintegration (false: the paper's from-scratch form)
loss:
  physics: true
  quat_weight: 0.1
  vec_weight: 0.02
  acc_weight: 5.0e-3
  vel_weight: 0.1
  pos_weight: 0.1
optim:
  steps: 3000
  lr: 1.0e-3
  weight_decay: 0.0
  batch_windows: 64
  tbptt_frames: 200
  grad_clip_norm: 0.5
augment:
  gyro_noise_std_rad_s: 0.0
  acc_noise_std_m_s2: 0.0
