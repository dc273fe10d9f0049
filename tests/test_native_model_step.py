"""The T = 1 model step through onnxruntime's C API (runtime/native/ort_step.c) against the reference, Python's
IOBinding (core/stateful_step.py): every shipped model, float and int8, the same bits at every step with the state
carried, reset and handed over to the chunked step; a file onnxruntime cannot load and a run that fails are
errors naming them, and a failed run leaves the state where it was."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from imuedge.core.errors import ModelError  # noqa: E402
from imuedge.core.model_directory import open_model_directory  # noqa: E402
from imuedge.core.onnx_session import open_session  # noqa: E402
from imuedge.core.stateful_step import StatefulStep  # noqa: E402

MODELS = sorted(p for p in (Path(__file__).resolve().parents[1] / "models").glob("*/onnx") if (p / "manifest.json").is_file())
STEPS = [(m, precision) for m in MODELS for precision in ("float", "int8")
         if open_model_directory(m).manifest.step_file_name(precision, 1) is not None]


@pytest.fixture(scope="module")
def lib(native_library):
    from imuedge.runtime.native.library import load_library
    from imuedge.runtime.native.ort_step import onnxruntime_c_library

    if onnxruntime_c_library()[0] is None:
        pytest.skip(onnxruntime_c_library()[1])
    return load_library()[0]


def _steps(lib, model, precision):
    from imuedge.runtime.native.ort_step import NativeStatefulStep

    directory = open_model_directory(model)
    path = directory.step_file(1, precision)
    return (StatefulStep(open_session(path), directory.manifest, 1, str(path)),
            NativeStatefulStep(lib, path, open_session(path), directory.manifest, 1, str(path)), directory)


@pytest.mark.parametrize("model,precision", STEPS, ids=[f"{m.parent.name}-{p}" for m, p in STEPS])
def test_the_c_step_gives_the_reference_bits_at_every_step(lib, model, precision):
    reference, native, _ = _steps(lib, model, precision)
    frames = np.random.default_rng(7).normal(0.0, [0.5, 0.5, 0.5, 3.0, 3.0, 9.8], size=(1500, 6)).astype(np.float32)
    for k, frame in enumerate(frames):
        if k == 900:  # a long gap: both back to the initial state
            reference.reset()
            native.reset()
        for expected, got in zip(reference.run(frame[None, None]), native.run(frame[None, None])):
            np.testing.assert_array_equal(expected, got, err_msg=f"step {k}")
    for name, value in reference.state().items():
        np.testing.assert_array_equal(value, native.state()[name], err_msg=name)


def test_the_stepper_takes_the_c_step_with_the_library_and_hands_state_to_the_chunked_step(lib):
    from imuedge.runtime.model_stepper import ModelStepper

    model = next(m for m, p in STEPS if open_model_directory(m).manifest.step_chunks("float") != [1])
    directory = open_model_directory(model)
    python, native = ModelStepper(directory), ModelStepper(directory, native_library=lib)
    assert "C API" in native.step_api and "IOBinding" in python.step_api, (native.step_api, python.step_api)
    rng = np.random.default_rng(3)
    for _ in range(3):
        block = rng.normal(size=(native.chunk_frames, 6)).astype(np.float32)
        for expected, got in zip(python.step_chunk(block), native.step_chunk(block)):
            np.testing.assert_array_equal(expected, got)
        for _ in range(20):
            gyr, acc = rng.normal(size=3), rng.normal(size=3)
            for expected, got in zip(python.step(gyr, acc), native.step(gyr, acc)):
                np.testing.assert_array_equal(expected, got)
    native.close()


def test_a_file_onnxruntime_cannot_load_is_an_error_naming_it(lib, tmp_path):
    from imuedge.runtime.native.ort_step import NativeStatefulStep

    model, precision = STEPS[0]
    directory = open_model_directory(model)
    path = directory.step_file(1, precision)
    broken = tmp_path / "broken.onnx"
    broken.write_bytes(b"not a model")
    with pytest.raises(ModelError, match="broken.onnx: onnxruntime cannot load it \\(C API CreateSession: "):
        NativeStatefulStep(lib, broken, open_session(path), directory.manifest, 1, str(path))


def test_a_failed_run_is_an_error_and_the_state_stays_current(lib):
    reference, native, _ = _steps(lib, *STEPS[0])
    for step in (reference, native):
        step.run(np.ones((1, 1, 6), np.float32))
    before = {k: v.copy() for k, v in native.state().items()}
    wrong = np.zeros((1, 2, 6), np.float32)  # the T = 1 graph takes [1, 1, 6]
    native._keep = wrong
    native._bind_tensor(native._current, 0, 0, "imu", wrong)
    with pytest.raises(ModelError, match="model step: Run: "):
        native.run()
    for name, value in before.items():
        np.testing.assert_array_equal(value, native.state()[name], err_msg=name)
    native._bind_tensor(native._current, 0, 0, "imu", native.frames)
    native.frames[...] = 2.0
    reference.frames[...] = 2.0
    for expected, got in zip(reference.run(), native.run()):
        np.testing.assert_array_equal(expected, got)


def test_the_compiled_library_does_not_link_onnxruntime(lib, native_library):
    """It takes the wheel's own library at run time (so it cross-builds with no onnxruntime at hand)."""
    from imuedge.runtime.native.ort_step import onnxruntime_c_library

    runtime, where = onnxruntime_c_library()
    assert Path(where).name.startswith("libonnxruntime.so") and ctypes.cast(runtime.OrtGetApiBase, ctypes.c_void_p).value
    assert b"libonnxruntime.so" not in Path(native_library).read_bytes()


def test_the_c_step_checks_the_graph_against_the_manifest_itself(lib):
    """With no Python session: the T = 10 graph given as the T = 1 step is refused, naming the file."""
    from imuedge.runtime.native.ort_step import NativeStatefulStep

    model = next(m for m, p in STEPS if open_model_directory(m).manifest.step_chunks("float") != [1])
    directory = open_model_directory(model)
    chunked = directory.step_file(max(directory.manifest.step_chunks("float")), "float")
    with pytest.raises(ModelError, match=f"{chunked.name}: input imu has shape"):
        NativeStatefulStep(lib, chunked, None, directory.manifest, 1, str(chunked))


def test_a_stepper_on_the_c_api_never_loads_the_onnxruntime_python_module(native_library):
    """One copy of onnxruntime in the process (the C library's), not the Python module's too."""
    import subprocess
    import sys

    model = next(m for m, p in STEPS if open_model_directory(m).manifest.step_chunks("float") != [1])
    code = ("import sys, numpy as np\n"
            "from imuedge.core.model_directory import open_model_directory\n"
            "from imuedge.runtime.model_stepper import ModelStepper\n"
            "from imuedge.runtime.native.library import load_library\n"
            f"stepper = ModelStepper(open_model_directory({str(model)!r}), 'float', load_library()[0])\n"
            "stepper.step(np.zeros(3), np.zeros(3)); stepper.step_chunk(np.zeros((stepper.chunk_frames, 6), np.float32))\n"
            "print(stepper.step_api.split(' (')[0], 'onnxruntime' in sys.modules)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "onnxruntime C API False", result.stdout
