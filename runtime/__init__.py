"""The vehicle loop: numpy + onnxruntime + python-can + pyserial + cantools + pymavlink. Never torch.

What the stages share (rotations, recordings, protocols, the manifest) is in ``imuedge.core``; this
package is only what runs on the vehicle: the links, decoders, estimator and loop.
"""
