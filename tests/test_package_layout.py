import subprocess
import sys

import imuedge


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_runtime_and_firmware_sim_import_no_torch():
    code = (
        "import sys\n"
        "import imuedge.runtime, imuedge.core.rotations, imuedge.core.recording, imuedge.core.recording_file\n"
        "import imuedge.firmware_sim\n"
        "import pkgutil, importlib\n"
        "for pkg in (imuedge.runtime, imuedge.firmware_sim):\n"
        "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
        "        importlib.import_module(m.name)\n"
        "loaded = sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.'))\n"
        "print(len(loaded))\n"
    )
    result = _run(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "0", "torch modules were loaded by the vehicle packages"


def test_baselines_do_not_need_torch():
    result = _run("import sys, imuedge.train.baselines.evaluate, imuedge.train.datasets.load, imuedge.train.metrics\n"
                  "print('torch' in sys.modules)")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_stages_are_subpackages_of_one_import_name():
    import imuedge.export
    import imuedge.firmware_sim
    import imuedge.runtime
    import imuedge.train

    for module in (imuedge.train, imuedge.export, imuedge.runtime, imuedge.firmware_sim):
        assert module.__name__.startswith("imuedge.")
    assert imuedge.__version__


def test_console_command_lists_subcommands():
    result = subprocess.run([sys.executable, "-m", "imuedge.cli", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    assert "baselines" in result.stdout
