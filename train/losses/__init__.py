"""Training losses: rotation increments (gyro denoisers) and DPI-LSTM's data + physics terms."""
