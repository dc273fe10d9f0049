task: gyro
name: ugdn_sim_auv
data:
  path: data/sim_auv
  train: []
  test: []
  validation:
  - auv_022
  - auv_023
  rate_hz: null
  rest_calibration: true
  rest_window_s: 15.0
model:
  kind: ugdn
  dropout: 0.1
  correction_scale_rad_s: 0.05
seed: 0
threads: 1
out: models/ugdn_sim_auv
loss:
  scales_frames:
  - 16
  - 32
  huber_delta_rad: 0.005
  loss_scale: 1000000.0
optim:
  steps: 750
  lr: 0.01
  weight_decay: 0.1
  restart_period_steps: 50
  min_lr: 1.0e-05
  batch_sequences: 8
  sequence_frames: 8192
  grad_clip_norm: null
  validate_every_steps: 50
augment:
  gyro_noise_std_rad_s: 0.001
  acc_noise_std_m_s2: 0.01
  gyro_bias_std_rad_s: 0.0003
  acc_bias_std_m_s2: 0.0
