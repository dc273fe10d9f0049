"""The one exception tree of imuedge.

Every error a user can cause (a malformed file, a bad config, a bad frame) is raised as one of
these, with a message that names the file, field or frame and the value that was expected.
"""


class ImuedgeError(Exception):
    """Base of every error imuedge raises on purpose."""


class DataError(ImuedgeError):
    """A recording or dataset file is missing, malformed or inconsistent."""


class ConfigError(ImuedgeError):
    """A YAML config has an unknown key, a missing key or a value of the wrong type."""


class ModelError(ImuedgeError):
    """A model directory, checkpoint or manifest is missing, altered or inconsistent."""


class ProtocolError(ImuedgeError):
    """A wire frame cannot be decoded (wrong length, unknown id, out-of-range field)."""


class TransportError(ImuedgeError):
    """A bus or serial port failed to open, went away or timed out."""


class TrainingError(ImuedgeError):
    """Training cannot go on (a non-finite loss): stopped with the step and what to look at, nothing written."""
