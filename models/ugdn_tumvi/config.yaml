task: gyro
name: ugdn_tumvi
data:
  path: ../shared/data/tumvi
  train:
  - dataset-room1
  - dataset-room3
  - dataset-room5
  test:
  - dataset-room2
  validation: []
  rate_hz: null
  rest_calibration: false
model:
  kind: ugdn
  dropout: 0.1
  correction_scale_rad_s: 0.05
seed: 0
threads: 2
out: models/ugdn_tumvi
loss:
  scales_frames:
  - 128
  - 256
  - 512
  huber_delta_rad: 0.005
  loss_scale: 1000000.0
optim:
  steps: 750
  lr: 0.01
  weight_decay: 0.1
  restart_period_steps: 50
  min_lr: 1.0e-05
  batch_sequences: 6
  sequence_frames: 8192
  grad_clip_norm: null
  validate_every_steps: 50
augment:
  gyro_noise_std_rad_s: 0.001
  acc_noise_std_m_s2: 0.01
  gyro_bias_std_rad_s: 0.0001
  acc_bias_std_m_s2: 0.0
