"""imuedge: gyro-denoising and inertial-pose networks from PyTorch to the vehicle computer.

Stages (each a subpackage): ``imuedge.core`` (what every stage shares), ``imuedge.train`` (PyTorch),
``imuedge.export`` (ONNX, int8), ``imuedge.runtime`` (onnxruntime loop on the vehicle, never torch) and
``imuedge.firmware_sim`` (simulated IMU/DVL firmware, never torch). The modules of this folder (cli, demo,
live_session, live_bench) are the application: they may use every stage, and no stage imports them.
"""

__version__ = "0.1.0"
