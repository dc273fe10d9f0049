"""Vehicle runtime: numpy + onnxruntime + python-can + pyserial + cantools + pymavlink. Never torch.

Also the home of the numpy maths and the recording type that firmware_sim/ and train/ share.
"""
