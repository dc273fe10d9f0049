"""The gyro denoisers' training (torch): batches, the trainer, inference on recordings, the classical calibration fit."""
