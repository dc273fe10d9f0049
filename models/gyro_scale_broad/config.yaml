task: gyro
name: gyro_scale_broad
data:
  path: ../shared/data/broad
  train:
  - '02_'
  - '05_'
  - '07_'
  - 09_
  - '10_'
  - '11_'
  - '14_'
  - '16_'
  - '18_'
  - '30_'
  - '31_'
  - '32_'
  - '33_'
  - '34_'
  - '35_'
  - '36_'
  test:
  - '03_'
  - '12_'
  - '15_'
  - '24_'
  - '25_'
  - '27_'
  validation: []
  validation_segment_fraction: 0.25
  rate_hz: null
  rest_calibration: true
  rest_window_s: 2.0
  gyro_limit_rad_s: 70.0
  accel_limit_m_s2: 1600.0
model:
  kind: gyro_calibration
  class: null
  args:
    diagonal: true
  output: correction
  dropout: 0.1
  correction_scale_rad_s: 0.05
seed: 0
threads: 2
out: models/gyro_scale_broad
loss:
  scales_frames:
  - 256
  - 512
  - 1024
  huber_delta_rad: 0.005
  loss_scale: 1000000.0
  correction_mean_weight: 0.0
optim:
  steps: 400
  lr: 0.001
  weight_decay: 0.0
  restart_period_steps: 400
  min_lr: 1.0e-06
  batch_sequences: 8
  sequence_frames: 8192
  grad_clip_norm: null
  validate_every_steps: 50
  ema_decay: null
  validation_metric: fused_total_deg
augment:
  gyro_noise_std_rad_s: 0.001
  acc_noise_std_m_s2: 0.01
  gyro_bias_std_rad_s: 0.0003
  gyro_scale_std: 0.0
  gyro_misalignment_std_rad: 0.0
  acc_bias_std_m_s2: 0.0
