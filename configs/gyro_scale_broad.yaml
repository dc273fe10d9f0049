# A per-axis gyro scale alone on BROAD (Laidig et al. 2021, CC BY 4.0): Ĉω = I + diag(δ), three numbers, on the
# rest-calibrated gyro, no network — the part of a calibration that transfers between power-ups
# (docs/gyro_pipelines.md). The denoisers' loss (rotation increments over 0.9–3.6 s), crops and augmentation; one
# cosine from lr 1e-3 to ~0; early stopping on the validation's error through the attitude filter the vehicle runs,
# step 0 (δ = 0, rest calibration itself) included, so δ departs from zero only where it pays there.
task: gyro
name: gyro_scale_broad
seed: 0
threads: 2
out: models/gyro_scale_broad
data:
  path: ../shared/data/broad
  train: ["02_", "05_", "07_", "09_", "10_", "11_", "14_", "16_", "18_", "30_", "31_", "32_", "33_", "34_", "35_", "36_"]
  validation_segment_fraction: 0.25  # early stopping on the last quarter of every training trial (docs/gyro_pipelines.md)
  test: ["03_", "12_", "15_", "24_", "25_", "27_"]
  rest_calibration: true
model:
  kind: gyro_calibration
  args: {diagonal: true}
loss:
  scales_frames: [256, 512, 1024]
  huber_delta_rad: 0.005
  loss_scale: 1.0e6
optim:
  steps: 400
  lr: 1.0e-3
  weight_decay: 0.0
  restart_period_steps: 400
  min_lr: 1.0e-6
  batch_sequences: 8
  sequence_frames: 8192
  validate_every_steps: 50
  validation_metric: fused_total_deg
augment:
  gyro_noise_std_rad_s: 1.0e-3
  acc_noise_std_m_s2: 1.0e-2
  gyro_bias_std_rad_s: 3.0e-4
