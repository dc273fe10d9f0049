"""Simulated IMU/DVL firmware: trajectories, sensor error models, streaming nodes. numpy only, never torch."""
