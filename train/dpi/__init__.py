"""DPI-LSTM (torch): windows and targets, the trainer, inference, and the pose evaluation of ``imuedge eval``."""
