"""Checkpoint → streaming ONNX (explicit state) → int8, with parity against the float model."""
