# DPI-LSTM on BROAD positions (optical, CC BY 4.0; velocity by central differences), the same
# split as ugdn_broad.yaml. Ablations by the same flags as dpi_lstm_sim_uav.yaml.
task: dpi
name: dpi_lstm_broad
seed: 0
threads: 2
out: out/dpi_broad
data:
  path: ../shared/data/broad
  train: ["02_", "05_", "07_", "09_", "10_", "11_", "14_", "16_", "18_", "30_", "31_", "32_", "33_", "34_", "35_", "36_"]
  test: ["03_", "12_", "15_", "24_", "25_", "27_"]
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
