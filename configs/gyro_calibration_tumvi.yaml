# The learned calibration alone on TUM-VI rooms (Schubert et al. 2018, CC BY 4.0): Ĉω = I + Δ on the raw gyro (the
# hand-held recordings do not start at rest). As configs/gyro_calibration_broad.yaml, with TUM-VI's loss scales;
# early stopping on room 5 (one room fewer to train on, never the test room).
task: gyro
name: gyro_calibration_tumvi
seed: 0
threads: 2
out: models/gyro_calibration_tumvi
data:
  path: ../shared/data/tumvi
  train: ["dataset-room1", "dataset-room3", "dataset-room5"]
  validation: ["dataset-room5"]
  test: ["dataset-room2"]
  rest_calibration: false
model:
  kind: gyro_calibration
loss:
  scales_frames: [128, 256, 512]
  huber_delta_rad: 0.005
  loss_scale: 1.0e6
optim:
  steps: 400
  lr: 1.0e-3
  weight_decay: 0.0
  restart_period_steps: 400
  min_lr: 1.0e-6
  batch_sequences: 6
  sequence_frames: 8192
  validate_every_steps: 50
  validation_metric: aoe_deg
augment:
  gyro_noise_std_rad_s: 1.0e-3
  acc_noise_std_m_s2: 1.0e-2
  gyro_bias_std_rad_s: 1.0e-4
