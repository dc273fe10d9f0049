"""``imuedge bundle``: one archive that installs the vehicle runtime with no network.

Inside ``imuedge-bundle/``: ``wheels/`` (this project's wheel, built from the checkout, and the wheels of the vehicle
install — the plain dependencies of pyproject.toml, no torch — for the target platform and Python, fetched by
``pip download --platform … --only-binary=:all:``), ``model/`` (the model directory, verified before it is packed),
``native/`` (the compiled per-sample paths, ``runtime/native/sample_path.c`` and ``mavlink_path.c`` with VQF, built
for the target CPU by its cross compiler; without one the bundle says so and the vehicle runs the pure-Python path),
``runtime.yaml`` (the given config, checked, with ``model: model``), ``imuedge.service`` (a systemd unit for
``imuedge run``: restart on failure, after the CAN interface or serial device of the config is up), ``install.sh``
(venv + ``pip install --no-index``, copies, ``imuedge verify``, the unit where systemd and root are there) and
``bundle.json`` (what is inside, with sha256).

pip does the resolving and fetching (it knows every platform tag rule); only the layout and the scripts are ours.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import tarfile
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import yaml

from imuedge.core.config import read_yaml_mapping
from imuedge.core.errors import ImuedgeError
from imuedge.core.model_directory import open_model_directory
from imuedge.runtime.native.library import NativeBuildError, build_library, library_name

BUNDLE_ROOT = "imuedge-bundle"
# manylinux tags a vehicle's glibc accepts (Debian 12 / Raspberry Pi OS 12: glibc 2.36; Ubuntu 22.04: 2.35)
PLATFORM_TAGS = {
    "aarch64": ["manylinux2014_aarch64", "manylinux_2_17_aarch64", "manylinux_2_27_aarch64", "manylinux_2_28_aarch64"],
    "x86_64": ["manylinux2014_x86_64", "manylinux_2_17_x86_64", "manylinux_2_27_x86_64", "manylinux_2_28_x86_64"],
}
SOURCE_ROOT = Path(__file__).resolve().parents[1]  # the checkout: pyproject.toml beside imuedge/


class BundleError(ImuedgeError):
    pass


def vehicle_requirements() -> list[str]:
    """The plain dependencies of the installed imuedge (no extras): what the vehicle needs."""
    requirements = metadata.requires("imuedge") or []
    return [r for r in requirements if "extra ==" not in r]


def _run(command: list[str], what: str) -> None:
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise BundleError(f"{what} failed ({' '.join(command[:4])} …):\n{result.stderr[-2000:]}")


def _project_wheel(wheels: Path) -> None:
    if not (SOURCE_ROOT / "pyproject.toml").is_file():
        raise BundleError(f"{SOURCE_ROOT}: no pyproject.toml: `imuedge bundle` builds the project wheel from a source checkout")
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", str(wheels),
          str(SOURCE_ROOT)], "building the imuedge wheel")


def _dependency_wheels(wheels: Path, platform: str, python_version: str) -> None:
    tags = [arg for tag in PLATFORM_TAGS[platform] for arg in ("--platform", tag)]
    _run([sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:", *tags, "--python-version", python_version,
          "--implementation", "cp", "-d", str(wheels), *vehicle_requirements()],
         f"fetching the {platform} wheels for Python {python_version} (pip download; needs the package index once)")


def _native_library(folder: Path, platform: str) -> str:
    """The compiled per-sample path for ``platform`` in ``folder``, built now; what the vehicle will run, in words."""
    try:
        path = build_library(folder / library_name(platform), platform)
    except NativeBuildError as exc:  # the bundle still installs and runs: the pure-Python path, said here and in run's summary
        return f"pure Python: {exc}"
    return f"compiled: native/{path.name}"


PREFIX = "@PREFIX@"  # the install folder, written in by install.sh (default /opt/imuedge)
LOG_KEYS = ("can_log", "recording", "mcap", "status")


def _link_path(config: dict[str, Any]) -> tuple[str, str | None]:
    """(the config key of the source's device, its value) for a serial device: slcan's port or MAVLink's."""
    source = config.get("source") or {}
    if source.get("transport") == "mavlink":
        return "source.mavlink.device", (source.get("mavlink") or {}).get("device")
    can = source.get("can") or {}
    if can.get("interface") in ("slcan", "serial"):
        return "source.can.channel", can.get("channel")
    return "source.can.channel", None  # socketcan (an interface name), python-can's named interfaces


def _vehicle_paths(data: dict[str, Any], keep_link: bool) -> list[str]:
    """The workstation's paths made the vehicle's, in place; returns what changed, in words. Logs go under the
    install's data folder (created by install.sh for the service's user); a source device that is not a device
    (a simulator's pty under /tmp) is refused unless ``keep_link``."""
    changes = [f"model: {data.get('model')} → {PREFIX}/model (this bundle's model)"]
    data["model"] = f"{PREFIX}/model"
    log = data.get("log") or {}
    for key in LOG_KEYS:
        if log.get(key):
            vehicle = f"{PREFIX}/data/{Path(str(log[key])).name}"
            if vehicle != log[key]:
                changes.append(f"log.{key}: {log[key]} → {vehicle}")
            log[key] = vehicle
    key, device = _link_path(data)
    if device and not str(device).startswith("/dev/"):
        if not keep_link:
            raise BundleError(f"{key} is {device}, which is not a device of the vehicle (/dev/…): give the vehicle's "
                              f"with --set {key}=/dev/ttyACM0 (your adapter's port), or --keep-link to keep {device} "
                              "(a simulator's pseudo-terminal, for a rehearsal)")
        changes.append(f"{key}: {device} kept (--keep-link)")
    return changes


def _bundle_config(config_path: Path, overrides: list[str] | None = None, keep_link: bool = False
                   ) -> tuple[dict[str, Any], list[str]]:
    """(the config as the vehicle will load it, what was rewritten): ``overrides`` applied, checked by the runtime's
    own loader, the model and the logs made the vehicle's."""
    from imuedge.core.config import apply_overrides
    from imuedge.runtime.runtime_config import load_runtime_config

    load_runtime_config(config_path, overrides)  # a config the runtime would refuse is refused here, not on the vehicle
    data = apply_overrides(read_yaml_mapping(config_path), overrides or [])
    return data, _vehicle_paths(data, keep_link)


def _systemd_escape_path(path: str) -> str:
    """``/dev/ttyACM0`` → ``dev-ttyACM0`` (systemd.unit(5): '/' → '-', '-' and other specials → \\xNN)."""
    parts = path.strip("/").split("/")
    return "-".join("".join(c if c.isalnum() or c in "_." else f"\\x{ord(c):02x}" for c in p) for p in parts)


def _device_unit(config: dict[str, Any]) -> str | None:
    """The systemd device unit the source needs: a socketcan interface, or the serial device of slcan/MAVLink."""
    source = config.get("source", {})
    if source.get("transport") == "mavlink":
        device = (source.get("mavlink") or {}).get("device", "")
    else:
        can = source.get("can") or {}
        if can.get("interface") == "socketcan":
            return f"sys-subsystem-net-devices-{_systemd_escape_path(str(can.get('channel', 'can0')))}.device"
        device = str(can.get("channel", ""))
    return f"{_systemd_escape_path(device)}.device" if str(device).startswith("/dev/") else None


def systemd_unit(config: dict[str, Any]) -> str:
    device = _device_unit(config)
    needs = f"BindsTo={device}\nAfter={device}\n" if device else ""
    return ("[Unit]\nDescription=imuedge vehicle runtime (corrected rates and poses from the IMU)\n" + needs
            + "StartLimitIntervalSec=0\n\n[Service]\nType=simple\nUser=@SERVICE_USER@\n"
            "# a serial adapter's port belongs to dialout\nSupplementaryGroups=dialout\nWorkingDirectory=@PREFIX@\n"
            "ExecStart=@PREFIX@/venv/bin/imuedge run --config @PREFIX@/runtime.yaml\n"
            "Restart=on-failure\nRestartSec=1\n# realtime: options in runtime.yaml need CAP_SYS_NICE / CAP_IPC_LOCK (README)\n"
            "AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK\n\n[Install]\nWantedBy=multi-user.target\n")


INSTALL_SH = r"""#!/bin/sh
# imuedge offline install: ./install.sh [PREFIX]   (default /opt/imuedge; no network needed)
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
PREFIX=${1:-/opt/imuedge}
PYTHON=${PYTHON:-python3}
want_arch=@ARCH@
want_python=@PYTHON_VERSION@
arch=$(uname -m)
[ "$arch" = "$want_arch" ] || { echo "install.sh: this bundle is for $want_arch, this machine is $arch" >&2; exit 2; }
have_python=$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
[ "$have_python" = "$want_python" ] || {
  echo "install.sh: this bundle's wheels are for Python $want_python, $PYTHON is $have_python (set PYTHON=...)" >&2; exit 2; }
mkdir -p "$PREFIX"
"$PYTHON" -m venv "$PREFIX/venv"
"$PREFIX/venv/bin/python" -m pip install --quiet --no-index --find-links "$HERE/wheels" imuedge
rm -rf "$PREFIX/model"
cp -R "$HERE/model" "$PREFIX/model"
# the service's user (IMUEDGE_USER, else the user who ran sudo, else this one) owns the logs' folder
SERVICE_USER=${IMUEDGE_USER:-${SUDO_USER:-$(id -un)}}
mkdir -p "$PREFIX/data"
[ "$(id -u)" != 0 ] || chown "$SERVICE_USER" "$PREFIX/data"
sed "s#@PREFIX@#$PREFIX#g" "$HERE/runtime.yaml" > "$PREFIX/runtime.yaml"
sed "s#@PREFIX@#$PREFIX#g; s#@SERVICE_USER@#$SERVICE_USER#g" "$HERE/imuedge.service" > "$PREFIX/imuedge.service"
echo "logs go to $PREFIX/data (owned by $SERVICE_USER); the config: $PREFIX/runtime.yaml"
# the compiled per-sample path, where the bundle has it: <venv>/lib/imuedge/ is where the runtime looks
if [ -f "$HERE/native/@NATIVE_LIB@" ]; then
  mkdir -p "$PREFIX/venv/lib/imuedge"
  cp "$HERE/native/@NATIVE_LIB@" "$PREFIX/venv/lib/imuedge/@NATIVE_LIB@"
fi
"$PREFIX/venv/bin/imuedge" verify --model "$PREFIX/model"
if [ "$(id -u)" = 0 ] && [ -d /run/systemd/system ] && command -v systemctl >/dev/null 2>&1; then
  cp "$PREFIX/imuedge.service" /etc/systemd/system/imuedge.service
  systemctl daemon-reload
  systemctl enable imuedge.service
  echo "installed; start it with: systemctl start imuedge   (logs: journalctl -u imuedge -f)"
else
  echo "installed in $PREFIX (systemd unit not installed: needs root and systemd; it is at $PREFIX/imuedge.service)"
fi
"""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def build_bundle(model_dir: str | Path, config_path: str | Path, platform: str, out: str | Path,
                 python_version: str = "3.11", overrides: list[str] | None = None, keep_link: bool = False
                 ) -> dict[str, Any]:
    if platform not in PLATFORM_TAGS:
        raise BundleError(f"--platform {platform!r}: one of {sorted(PLATFORM_TAGS)} (onnxruntime has no 32-bit ARM wheel)")
    directory = open_model_directory(model_dir)  # every sha256 checked before anything is packed
    config, rewritten = _bundle_config(Path(config_path), overrides, keep_link)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / BUNDLE_ROOT
        wheels = root / "wheels"
        wheels.mkdir(parents=True)
        _project_wheel(wheels)
        _dependency_wheels(wheels, platform, python_version)
        shutil.copytree(directory.path, root / "model")
        vehicle_yaml = yaml.safe_dump(config, sort_keys=False)
        (root / "runtime.yaml").write_text(f"# from {Path(config_path).name}, its paths made the vehicle's; {PREFIX} is "
                                           "the install folder (install.sh writes it in)\n" + vehicle_yaml)
        (root / "imuedge.service").write_text(systemd_unit(config))
        install = root / "install.sh"
        native = _native_library(root / "native", platform)
        install.write_text(INSTALL_SH.replace("@ARCH@", platform).replace("@PYTHON_VERSION@", python_version)
                           .replace("@NATIVE_LIB@", library_name(platform)))
        install.chmod(0o755)
        contents = {str(p.relative_to(root)): _sha256(p) for p in sorted(root.rglob("*")) if p.is_file()}
        manifest = {"platform": platform, "python": python_version, "model_kind": directory.manifest.model_kind.value,
                    "sample_path": native,
                    "requirements": vehicle_requirements(), "files": contents}
        (root / "bundle.json").write_text(json.dumps(manifest, indent=1) + "\n")
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".partial")
        with tarfile.open(partial, "w:gz") as archive:
            archive.add(root, arcname=BUNDLE_ROOT)
        partial.replace(out)
    return {"out": str(out), "bytes": out.stat().st_size, "platform": platform, "python": python_version,
            "wheels": sorted(n for n in contents if n.startswith("wheels/")), "sample_path": native,
            "rewritten": rewritten, "vehicle_config": vehicle_yaml}
