task: dpi
name: dpi_lstm_stateful
data:
  path: data/sim_uav
  train: []
  test: []
  validation: []
  rate_hz: null
  rest_calibration: true
  rest_window_s: 2.0
seed: 0
threads: 1
out: out/dpi_sim_uav_residual_dpi_lstm_stateful
model:
  window_frames: 40
  hidden: 128
  layers: 2
  branch_hidden: 64
  dual_branch: true
  form: stateful
  residual: true
loss:
  physics: true
  quat_weight: 0.1
  vec_weight: 0.02
  acc_weight: 0.005
  vel_weight: 0.1
  pos_weight: 0.1
optim:
  steps: 3000
  lr: 0.001
  weight_decay: 0.0
  batch_windows: 64
  tbptt_frames: 200
  grad_clip_norm: 0.5
augment:
  gyro_noise_std_rad_s: 0.0
  acc_noise_std_m_s2: 0.0
  gyro_bias_std_rad_s: 0.0
  gyro_scale_std: 0.0
  gyro_misalignment_std_rad: 0.0
  acc_bias_std_m_s2: 0.0
