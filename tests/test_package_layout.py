import subprocess
import sys
from pathlib import Path


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_runtime_and_firmware_sim_import_no_torch():
    code = (
        "import sys\n"
        "import imuedge.core.rotations, imuedge.core.recording, imuedge.core.recording_file\n"
        "import imuedge.runtime, imuedge.firmware_sim\n"
        "import pkgutil, importlib\n"
        "for pkg in (imuedge.core, imuedge.runtime, imuedge.firmware_sim):\n"
        "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
        "        importlib.import_module(m.name)\n"
        "loaded = sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.'))\n"
        "print(len(loaded))\n"
    )
    result = _run(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "0", "torch modules were loaded by the vehicle packages"


def test_the_readers_and_the_evaluation_do_not_need_torch():
    """``convert``, ``baselines`` and ``sim stream --replay`` read recordings and score classical pipelines: every
    module of train/datasets and train/evaluation imports without torch."""
    result = _run("import importlib, pkgutil, sys\n"
                  "import imuedge.train.datasets, imuedge.train.evaluation\n"
                  "for pkg in (imuedge.train.datasets, imuedge.train.evaluation):\n"
                  "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
                  "        importlib.import_module(m.name)\n"
                  "print('torch' in sys.modules)")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_every_source_folder_is_a_package_that_a_plain_install_ships():
    """pyproject lists each package and maps each stage folder under the one import name ``imuedge``; a folder
    with an ``__init__.py`` that is not listed would be missing from a wheel (an editable install hides that)."""
    from pathlib import Path

    import tomllib

    repo = Path(__file__).resolve().parents[1]
    setup = tomllib.loads((repo / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {"imuedge": "imuedge", **{k: v for k, v in setup["package-dir"].items() if k != "imuedge"}}
    on_disk = set()
    for package, folder in folders.items():
        for init in (repo / folder).rglob("__init__.py"):
            relative = init.parent.relative_to(repo / folder).parts
            on_disk.add(".".join((package, *relative)))
    # a folder of data only (VQF's C++ source) is a package too, for its files to ship; it holds no Python
    data_only = {p for p in setup["packages"] if p in setup["package-data"] and p not in on_disk}
    for package in data_only:
        folder = repo / folders[package.rsplit(".", 2)[0]] / "/".join(package.split(".")[2:])
        assert folder.is_dir() and not list(folder.glob("*.py")), package
    assert on_disk | data_only == set(setup["packages"])
    assert set(folders) == {"imuedge", "imuedge.core", "imuedge.train", "imuedge.export", "imuedge.runtime", "imuedge.firmware_sim"}
    assert "*.dbc" in setup["package-data"]["imuedge.core.protocol"] and (repo / "core/protocol/imuedge.dbc").is_file()
    import imuedge

    assert imuedge.__version__


def test_console_command_lists_subcommands():
    result = subprocess.run([sys.executable, "-m", "imuedge.cli", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    assert "baselines" in result.stdout


def test_every_module_of_every_stage_imports():
    """A name moved from one module to another is found here, not by the first command that happens to import it."""
    result = _run("import importlib, pkgutil\n"
                  "import imuedge, imuedge.core, imuedge.runtime, imuedge.firmware_sim, imuedge.train, imuedge.export\n"
                  "names = []\n"
                  "for pkg in (imuedge, imuedge.core, imuedge.runtime, imuedge.firmware_sim, imuedge.train, imuedge.export):\n"
                  "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
                  "        if m.name.endswith('__main__'):\n"
                  "            continue\n"
                  "        importlib.import_module(m.name)\n"
                  "        names.append(m.name)\n"
                  "print(len(names))")
    assert result.returncode == 0, result.stderr
    assert int(result.stdout.strip()) > 100


def test_the_wheel_builds_without_a_warning(tmp_path):
    """No build warning a user cannot act on: the licence is an SPDX expression, VQF's source a package of its own."""
    import shutil

    repo = Path(__file__).resolve().parents[1]
    source = tmp_path / "source"  # a copy: building in place would leave build/ in the checkout
    top_level = {".venv", ".git", "build", "out", "models", "docs", "data"}  # not part of the wheel

    def ignored(folder, names):
        return [n for n in names if (Path(folder) == repo and n in top_level) or n.endswith((".so", ".egg-info"))]

    shutil.copytree(repo, source, ignore=ignored)
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path),
                             str(source)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    output = result.stdout + result.stderr
    noted = [line for line in output.splitlines() if "Warning" in line or "deprecated" in line.lower()]
    assert not noted, noted
    assert list(tmp_path.glob("imuedge-*.whl"))
