"""What every stage shares, and nothing else: the exception tree, YAML configs onto dataclasses,
rotation maths in numpy, the recording type and its file, constants, rest statistics, batch
navigation maths, the wire protocols, and the model directory with its typed manifest.

numpy, pyyaml, cantools and onnxruntime (lazily) only: never torch, never another stage.
Import direction (tests/test_layering.py): core ← runtime, firmware_sim, train; train ← export;
the application modules (imuedge.cli, demo, live_session, live_bench) are imported by no stage.
"""
