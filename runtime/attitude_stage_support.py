"""Whether this install can run an attitude stage, by the name a pipeline gives it (``ShippedPipeline
.attitude_filter``: ``integrate``, ``mahony``, ``vqf``, ``vqf9d``, each VQF one with ``+bias_estimation`` or not),
and with what: ``imuedge verify`` (so the bundle's install.sh) refuses a model directory whose shipped pipeline
the install cannot run, before the service ever starts it."""

from __future__ import annotations

import importlib.util

from imuedge.core.attitude_filter import VQF_FILTERS

KNOWN_FILTERS = ("integrate", "mahony", *VQF_FILTERS)
# which sources carry a magnetometer: the project's CAN frames (IMU_MAG) and MAVLink's HIGHRES_IMU (xmag/ymag/zmag)
VQF9D_NEEDS_MAGNETOMETER = ("vqf9d needs the source's magnetometer: the imuedge CAN protocol's IMU_MAG or MAVLink "
                            "HIGHRES_IMU's xmag/ymag/zmag; J1939 has no magnetometer PGN")


def source_magnetometer_problem(source_cfg) -> str | None:
    """Why this source cannot deliver a magnetometer reading (None: it can)."""
    if source_cfg.transport == "can" and source_cfg.can.protocol == "j1939":
        return f"source.can.protocol j1939: {VQF9D_NEEDS_MAGNETOMETER}"
    return None


def filter_of(attitude_filter: str) -> str:
    """``vqf+bias_estimation`` → ``vqf``."""
    return attitude_filter.split("+", 1)[0]


def attitude_stage_backend(attitude_filter: str) -> tuple[str | None, str | None]:
    """(what runs it here, None) or (None, why it cannot run here)."""
    name = filter_of(attitude_filter)
    if name not in KNOWN_FILTERS:
        return None, f"attitude filter {attitude_filter!r} is none this runtime has ({', '.join(KNOWN_FILTERS)})"
    if name not in VQF_FILTERS:
        return "imuedge's own code", None
    from imuedge.runtime.native.library import load_library

    library, where = load_library()
    if library is not None:
        return f"VQF's C++ in the native library ({where})", None
    if importlib.util.find_spec("vqf") is not None:
        return "the vqf package", None
    return None, (f"attitude filter {name} needs VQF: neither the native library ({where}) nor the vqf package is "
                  "installed")


def pipeline_problem(manifest) -> str | None:
    """Why this install cannot run the model directory's shipped pipeline (None: it can, or none is shipped)."""
    pipeline = manifest.pipeline
    if pipeline is None:
        return None
    _, problem = attitude_stage_backend(pipeline.attitude_filter)
    return None if problem is None else f"the shipped pipeline {pipeline.name} cannot run here: {problem}"
