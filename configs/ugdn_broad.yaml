# UGDN on BROAD (Laidig et al. 2021, CC BY 4.0). Split by recording: the test trials include the
# whole bias cluster of 03/12/24/25/27 (≈ 0.49, −0.18, −0.25 °/s) and the single trial 15, so no
# test bias was seen in training. Input: gyro minus the start-up rest bias (every trial starts at rest).
task: gyro
name: ugdn_broad
seed: 0
threads: 2
out: models/ugdn_broad
data:
  path: ../shared/data/broad
  train: ["02_", "05_", "07_", "09_", "10_", "11_", "14_", "16_", "18_", "30_", "31_", "32_", "33_", "34_", "35_", "36_"]
  validation: ["05_", "33_"]  # taken out of train: early stopping on their AOE
  test: ["03_", "12_", "15_", "24_", "25_", "27_"]
  rest_calibration: true
model:
  kind: ugdn
  dropout: 0.1
  correction_scale_rad_s: 0.05
loss:
  scales_frames: [256, 512, 1024]  # 0.9–3.6 s: over a few frames the optical reference's own noise swamps the gyro error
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
