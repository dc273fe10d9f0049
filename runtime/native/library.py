"""The compiled per-sample path (``sample_path.c``): where its shared library is, how it is built, and loading it.

A plain C library loaded with ctypes, not a CPython extension: it has no Python headers to match, so one C
compiler for the vehicle (``aarch64-linux-gnu-gcc`` on a workstation, ``cc`` on the vehicle itself) builds it for
every Python version, and ``imuedge bundle`` cross-builds it with no arm64 Python at hand.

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
from pathlib import Path

from imuedge.core.errors import ImuedgeError

SOURCE = Path(__file__).with_name("sample_path.c")
ABI_VERSION = 1  # IE_ABI_VERSION in sample_path.c: a library of another version is not loaded
# no fused multiply-add (GCC contracts by default on aarch64): every double equals the pure-Python path's
CFLAGS = ("-O2", "-shared", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden", "-std=c11", "-D_DEFAULT_SOURCE",
          "-Wall", "-Wextra", "-Werror")
CROSS_COMPILERS = {"aarch64": "aarch64-linux-gnu-gcc", "x86_64": "x86_64-linux-gnu-gcc"}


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


def compiler_for(machine: str) -> str | None:
    """This machine's ``cc`` for its own CPU, else the Debian cross compiler for ``machine``, if installed."""
    if machine == platform.machine():
        for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
            if name and shutil.which(name):
                return name
    cross = CROSS_COMPILERS.get(machine)
    return cross if cross and shutil.which(cross) else None


def build_library(out: Path | None = None, machine: str | None = None) -> Path:
    """Compile ``sample_path.c`` for ``machine`` (default this one) to ``out`` (default this package folder)."""
    machine = machine or platform.machine()
    compiler = compiler_for(machine)
    if compiler is None:
        wanted = "a C compiler (cc)" if machine == platform.machine() else f"{CROSS_COMPILERS.get(machine, 'a cross compiler')}"
        raise NativeBuildError(f"no compiler for {machine}: install {wanted} (Debian: apt install "
                               f"{'gcc' if machine == platform.machine() else 'gcc-' + machine + '-linux-gnu'})")
    out = Path(out) if out is not None else Path(__file__).with_name(library_name(machine))
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".partial")
    result = subprocess.run([compiler, *CFLAGS, "-o", str(partial), str(SOURCE), "-lm"], capture_output=True, text=True)
    if result.returncode != 0:
        partial.unlink(missing_ok=True)
        raise NativeBuildError(f"{compiler} failed on {SOURCE.name}:\n{result.stderr[-2000:]}")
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
        "ie_rx_push": ([c_void_p, ctypes.c_char_p, c_size_t], c_int), "ie_rx_read_fd": ([c_void_p, c_int], c_int),
        "ie_rx_has_line": ([c_void_p], c_int), "ie_rx_clear": ([c_void_p], None), "ie_rx_next": ([c_void_p], c_int),
        "ie_encode_outputs": ([c_void_p, c_int, *[c_double] * 7, c_int, *[c_double] * 3], c_int),
        "ie_integrate_attitude": ([double_p, c_double, c_double, c_double, c_double], None),
        "ie_preintegrate": ([double_p, double_p, double_p, *[c_double] * 7], None),
    }
    for name, (argtypes, restype) in signatures.items():
        function = getattr(lib, name)
        function.argtypes, function.restype = argtypes, restype
