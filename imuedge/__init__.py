"""imuedge: gyro-denoising and inertial-pose networks from PyTorch to the vehicle computer.

Stages (each a subpackage): ``imuedge.train`` (PyTorch), ``imuedge.export`` (ONNX, int8),
``imuedge.runtime`` (onnxruntime loop on the vehicle, never torch) and
``imuedge.firmware_sim`` (simulated IMU/DVL firmware, never torch).
"""

__version__ = "0.1.0"
