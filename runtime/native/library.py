"""The compiled per-sample paths (``sample_path.c`` for slcan, ``mavlink_path.c`` for MAVLink 2) and VQF's C++
(``vqf/``, behind ``vqf_bridge.cpp``): where their shared library is, how it is built, and loading it.

A plain C-ABI library loaded with ctypes, not a CPython extension: it has no Python headers to match, so one
compiler pair for the vehicle (``aarch64-linux-gnu-gcc``/``-g++`` on a workstation, ``cc``/``c++`` on the vehicle
itself) builds it for every Python version, and ``imuedge bundle`` cross-builds it with no arm64 Python at hand.
VQF is in it because the ``vqf`` package has no aarch64 wheel: the vehicle's attitude stage is the same C++.

Where it is looked for, first found wins: ``$IMUEDGE_SAMPLE_PATH_LIB``; ``<venv>/lib/imuedge/`` (where the bundle's
install.sh puts it); this package folder (``imuedge build-native`` writes it there for a checkout).
"""

from __future__ import annotations

import ctypes
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from imuedge.core.errors import ImuedgeError

C_SOURCES = tuple(Path(__file__).with_name(name)
                  for name in ("sample_path.c", "mavlink_path.c", "strapdown.c", "ort_step.c", "estimator_lane.c",
                               "sample_loop.c"))
CXX_SOURCES = (Path(__file__).with_name("vqf_bridge.cpp"), Path(__file__).parent / "vqf" / "vqf.cpp")
ABI_VERSION = 10  # IE_ABI_VERSION in sample_path.c: a library of another version is not loaded
# no fused multiply-add (GCC contracts by default on aarch64): every double equals the pure-Python path's
COMMON_FLAGS = ("-O2", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden")
CFLAGS = (*COMMON_FLAGS, "-std=c11", "-D_DEFAULT_SOURCE", "-Wall", "-Wextra", "-Werror")
CXXFLAGS = (*COMMON_FLAGS, "-std=c++11", "-fno-exceptions", "-fno-rtti")
# libstdc++ linked in: the vehicle's needs no particular version of it
LDFLAGS = ("-shared", "-static-libstdc++", "-static-libgcc", "-lm")
CROSS_COMPILERS = {"aarch64": ("aarch64-linux-gnu-gcc", "aarch64-linux-gnu-g++"),
                   "x86_64": ("x86_64-linux-gnu-gcc", "x86_64-linux-gnu-g++")}


class NativeBuildError(ImuedgeError):
    pass


def library_name(machine: str | None = None) -> str:
    return f"libimuedge_sample_path.{machine or platform.machine()}.so"


def candidate_paths() -> list[Path]:
    paths = []
    if os.environ.get("IMUEDGE_SAMPLE_PATH_LIB"):
        paths.append(Path(os.environ["IMUEDGE_SAMPLE_PATH_LIB"]))
    paths.append(Path(sys.prefix) / "lib" / "imuedge" / library_name())
    paths.append(Path(__file__).with_name(library_name()))
    return paths


def compilers_for(machine: str) -> tuple[str, str] | None:
    """(C, C++) compilers: this machine's own for its CPU, else the Debian cross pair for ``machine``, if installed."""
    if machine == platform.machine():
        c = next((n for n in (os.environ.get("CC"), "cc", "gcc", "clang") if n and shutil.which(n)), None)
        cxx = next((n for n in (os.environ.get("CXX"), "c++", "g++", "clang++") if n and shutil.which(n)), None)
        if c and cxx:
            return c, cxx
    cross = CROSS_COMPILERS.get(machine)
    return cross if cross and all(shutil.which(n) for n in cross) else None


def _compile(command: list[str], what: str) -> None:
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise NativeBuildError(f"{command[0]} failed on {what}:\n{result.stderr[-2000:]}")


def build_library(out: Path | None = None, machine: str | None = None) -> Path:
    """Compile ``sample_path.c`` and VQF for ``machine`` (default this one) to ``out`` (default this package folder)."""
    machine = machine or platform.machine()
    compilers = compilers_for(machine)
    if compilers is None:
        own = machine == platform.machine()
        wanted = "a C and a C++ compiler (cc, c++)" if own else " and ".join(CROSS_COMPILERS.get(machine, ("a cross compiler",)))
        debian = "gcc g++" if own else f"gcc-{machine}-linux-gnu g++-{machine}-linux-gnu"
        raise NativeBuildError(f"no compilers for {machine}: install {wanted} (Debian: apt install {debian})")
    c, cxx = compilers
    out = Path(out) if out is not None else Path(__file__).with_name(library_name(machine))
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    with tempfile.TemporaryDirectory(prefix="imuedge-native-") as scratch:
        objects = []
        for source in (*C_SOURCES, *CXX_SOURCES):
            obj = str(Path(scratch) / (source.stem + ".o"))
            flags = CFLAGS if source.suffix == ".c" else CXXFLAGS
            _compile([c if source.suffix == ".c" else cxx, *flags, "-c", "-o", obj, str(source)], source.name)
            objects.append(obj)
        try:
            _compile([cxx, *COMMON_FLAGS, "-o", str(partial), *objects, *LDFLAGS], out.name)
        except NativeBuildError:
            partial.unlink(missing_ok=True)
            raise
    partial.replace(out)
    return out


def load_library() -> tuple[ctypes.CDLL | None, str]:
    """(the library, where it was loaded from) or (None, why not)."""
    for path in candidate_paths():
        if not path.is_file():
            continue
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as exc:
            return None, f"{path}: {exc}"
        version = lib.ie_abi_version()
        if version != ABI_VERSION:
            return None, f"{path}: ABI version {version}, this imuedge needs {ABI_VERSION} (rebuild: imuedge build-native)"
        _declare(lib)
        return lib, str(path)
    return None, "no compiled sample path (" + ", ".join(str(p) for p in candidate_paths()) + "); build it: imuedge build-native"


def _declare(lib: ctypes.CDLL) -> None:
    """Argument and result types: ctypes would otherwise pass every float as an int."""
    c_int, c_double, c_void_p, c_size_t = ctypes.c_int, ctypes.c_double, ctypes.c_void_p, ctypes.c_size_t
    int_p, double_p = ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(c_double)
    signatures = {
        "ie_path_size": ([], c_size_t), "ie_event_offset": ([], c_size_t), "ie_line_offset": ([], c_size_t),
        "ie_out_offset": ([], c_size_t), "ie_path_init": ([c_void_p], None),
        "ie_set_packer": ([c_void_p, c_int, c_int, c_int, c_int, int_p, int_p, int_p, double_p, double_p], None),
        "ie_set_limits": ([c_void_p, int_p, c_int, *[c_double] * 7], None),
        "ie_reset_pairing": ([c_void_p], None),
        "ie_set_j1939": ([c_void_p, c_int, c_int, int_p, double_p, int_p, double_p, c_double, c_double], None),
        "ie_arrival_next": ([c_void_p, c_double, c_double], c_int),
        "ie_rx_push": ([c_void_p, ctypes.c_char_p, c_size_t], c_int), "ie_rx_read_fd": ([c_void_p, c_int], c_int),
        "ie_rx_has_line": ([c_void_p], c_int), "ie_rx_clear": ([c_void_p], None), "ie_rx_next": ([c_void_p], c_int),
        "ie_encode_outputs": ([c_void_p, c_int, *[c_double] * 7, c_int, *[c_double] * 3], c_int),
        "ie_log_offset": ([], c_size_t), "ie_log_record_size": ([], c_size_t), "ie_set_logging": ([c_void_p, c_int], None),
        "ie_log_frame": ([c_void_p, c_double, c_int, c_int, c_int, ctypes.c_char_p], None),
        "ie_integrate_attitude": ([double_p, c_double, c_double, c_double, c_double], None),
        "ie_preintegrate": ([double_p, double_p, double_p, *[c_double] * 7], None),
        "ie_vqf_new": ([c_double, c_double, c_int, c_int], c_void_p), "ie_vqf_free": ([c_void_p], None),
        "ie_vqf_reset": ([c_void_p, double_p], None), "ie_vqf_set_mag_ref": ([c_void_p, c_double, c_double], None),
        "ie_vqf_update": ([c_void_p, double_p, double_p, double_p, c_int, double_p], c_int),
        "ie_mav_size": ([], c_size_t), "ie_mav_event_offset": ([], c_size_t), "ie_mav_unit_offset": ([], c_size_t),
        "ie_mav_out_offset": ([], c_size_t), "ie_mav_init": ([c_void_p, c_int, c_int], None),
        "ie_mav_rx_push": ([c_void_p, ctypes.c_char_p, c_size_t], c_int), "ie_mav_rx_read_fd": ([c_void_p, c_int], c_int),
        "ie_mav_rx_clear": ([c_void_p], None), "ie_mav_rx_has_unit": ([c_void_p], c_int), "ie_mav_next": ([c_void_p], c_int),
        "ie_mav_encode_outputs": ([c_void_p, c_int, ctypes.c_int64, c_void_p, c_void_p, c_void_p, c_int, c_void_p], c_int),
        "ie_step_open": ([c_void_p, ctypes.c_char_p, ctypes.c_char_p], c_void_p), "ie_step_free": ([c_void_p], None),
        "ie_step_bind": ([c_void_p, c_int, c_int, c_int, ctypes.c_char_p, c_void_p, c_size_t,
                          ctypes.POINTER(ctypes.c_int64), c_int, c_int], c_int),
        "ie_step_run": ([c_void_p, c_int], c_int), "ie_step_error": ([c_void_p], ctypes.c_char_p),
        "ie_step_count": ([c_void_p, c_int], c_int),
        "ie_step_describe": ([c_void_p, c_int, c_int, ctypes.c_char_p, c_size_t, ctypes.POINTER(c_int),
                              ctypes.POINTER(ctypes.c_int64), c_int], c_int),
        "ie_mahony_update": ([double_p, double_p, *[c_double] * 9], None),
        "ie_lane_step": ([c_void_p, c_int], c_int), "ie_lane_finish": ([c_void_p, c_int, c_double], None),
        "ie_loop_run": ([c_void_p], c_int), "ie_loop_size": ([], c_size_t),
    }
    for name, (argtypes, restype) in signatures.items():
        function = getattr(lib, name)
        function.argtypes, function.restype = argtypes, restype
