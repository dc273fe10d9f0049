# UGDN on TUM-VI rooms (Schubert et al. 2018, CC BY 4.0), Brossard et al.'s protocol: train on rooms 1, 3, 5,
# test on room 2. No rest calibration: the hand-held recordings do not start at rest, and the BMI160 is factory-calibrated.
task: gyro
name: ugdn_tumvi
seed: 0
threads: 2
out: models/ugdn_tumvi
data:
  path: ../shared/data/tumvi
  train: ["dataset-room1", "dataset-room3", "dataset-room5"]
  test: ["dataset-room2"]
  rest_calibration: false
model:
  kind: ugdn
  dropout: 0.1
  correction_scale_rad_s: 0.05
loss:
  scales_frames: [128, 256, 512]  # 0.64–2.6 s: over a few frames the mocap's own noise swamps the gyro error
  huber_delta_rad: 0.005
  loss_scale: 1.0e6
optim:
  steps: 750
  lr: 0.01
  weight_decay: 0.1
  restart_period_steps: 50
  min_lr: 1.0e-5
  batch_sequences: 6
  sequence_frames: 8192
augment:
  gyro_noise_std_rad_s: 1.0e-3
  acc_noise_std_m_s2: 1.0e-2
  gyro_bias_std_rad_s: 1.0e-4
  acc_bias_std_m_s2: 0.0
