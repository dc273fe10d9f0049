"""``imuedge bundle``: the systemd unit follows the config's device, the config is checked and points at the bundle's
model, a tampered model is refused before anything is packed, and an x86_64 bundle installs with no index
(``pip --no-index``) into a fresh venv where ``imuedge verify`` passes. (aarch64: scripts/arm64_check.sh in CI.)"""

import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest
import yaml

from imuedge.bundle import BUNDLE_ROOT, _bundle_config, _systemd_escape_path, build_bundle, systemd_unit
from imuedge.core.errors import ConfigError, ModelError

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "ugdn_sim_auv" / "onnx"
CONFIG = REPO / "configs" / "runtime_auv_slcan.yaml"


@pytest.mark.parametrize(("source", "device"), [
    ({"transport": "can", "can": {"interface": "socketcan", "channel": "can0"}}, "sys-subsystem-net-devices-can0.device"),
    ({"transport": "can", "can": {"interface": "slcan", "channel": "/dev/ttyACM0"}}, "dev-ttyACM0.device"),
    ({"transport": "mavlink", "mavlink": {"device": "/dev/serial/by-id/usb-FC-if00"}},
     r"dev-serial-by\x2did-usb\x2dFC\x2dif00.device"),
    ({"transport": "can", "can": {"interface": "slcan", "channel": "/tmp/imuedge-slcan"}}, None),
])
def test_the_unit_starts_after_the_configs_device(source, device):
    unit = systemd_unit({"model": "model", "source": source})
    assert "Restart=on-failure" in unit and "ExecStart=@PREFIX@/venv/bin/imuedge run --config @PREFIX@/runtime.yaml" in unit
    if device is None:
        assert "BindsTo" not in unit
    else:
        assert f"BindsTo={device}\nAfter={device}" in unit


def test_systemd_escaping_matches_systemd_escape():
    if shutil.which("systemd-escape") is None:
        pytest.skip("systemd-escape not installed")
    for path in ("/dev/ttyACM0", "/dev/serial/by-id/usb-FC-if00", "/dev/tty.usb modem"):
        expected = subprocess.run(["systemd-escape", "--path", path], capture_output=True, text=True, check=True).stdout.strip()
        assert _systemd_escape_path(path) == expected


def test_the_bundled_config_is_checked_and_points_at_the_bundles_model(tmp_path):
    config, _ = _bundle_config(CONFIG, keep_link=True)
    assert config["model"] == "@PREFIX@/model" and config["source"] == yaml.safe_load(CONFIG.read_text())["source"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(CONFIG.read_text().replace("stale_after_s: 0.1", "stale_after_s: -1"))
    with pytest.raises(ConfigError, match="stale_after_s"):
        _bundle_config(bad, keep_link=True)


def test_the_vehicle_config_has_the_vehicles_paths_and_refuses_a_workstation_link():
    from imuedge.bundle import BundleError

    with pytest.raises(BundleError, match="source.can.channel is /tmp/imuedge-slcan.*--set source.can.channel=/dev/"):
        _bundle_config(CONFIG)
    config, changes = _bundle_config(CONFIG, ["source.can.channel=/dev/ttyACM0", "log.status=/tmp/x/status.json"])
    assert config["source"]["can"]["channel"] == "/dev/ttyACM0"
    assert config["log"]["recording"] == "@PREFIX@/data/runtime_auv.imurec.npz"
    assert config["log"]["mcap"] == "@PREFIX@/data/runtime_auv.mcap"
    assert config["log"]["status"] == "@PREFIX@/data/status.json"  # a workstation's temporary folder never rides along
    assert "log.status: /tmp/x/status.json → @PREFIX@/data/status.json" in changes
    kept, changes = _bundle_config(CONFIG, keep_link=True)
    assert kept["source"]["can"]["channel"] == "/tmp/imuedge-slcan" and any("--keep-link" in c for c in changes)


def test_a_tampered_model_is_refused_before_packing(tmp_path):
    model = tmp_path / "onnx"
    shutil.copytree(MODEL, model)
    data = bytearray((model / "model.onnx").read_bytes())
    data[100] ^= 0xFF
    (model / "model.onnx").write_bytes(bytes(data))
    with pytest.raises(ModelError, match="model.onnx"):
        build_bundle(model, CONFIG, "x86_64", tmp_path / "b.tar.gz", keep_link=True)
    assert not (tmp_path / "b.tar.gz").exists()


def _index_reachable() -> bool:
    probe = subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:",
                            "-d", "/tmp/imuedge-pip-probe", "pyserial==3.5"], capture_output=True, timeout=120)
    return probe.returncode == 0


@pytest.mark.slow
def test_an_x86_64_bundle_installs_offline_and_verifies(tmp_path):
    if not _index_reachable():
        pytest.skip("no package index reachable: building a bundle fetches the vehicle's wheels once")
    python = f"{sys.version_info[0]}.{sys.version_info[1]}"
    result = build_bundle(MODEL, CONFIG, "x86_64", tmp_path / "bundle.tar.gz", python,
                          ["source.can.channel=/dev/ttyACM0"])
    assert result["bytes"] < 70e6
    names = " ".join(result["wheels"])
    assert "imuedge-" in names and "onnxruntime-" in names and "torch" not in names
    with tarfile.open(tmp_path / "bundle.tar.gz") as archive:
        archive.extractall(tmp_path / "x", filter="data")
    prefix = tmp_path / "installed"
    install = subprocess.run([str(tmp_path / "x" / BUNDLE_ROOT / "install.sh"), str(prefix)], capture_output=True, text=True,
                             env={"PATH": "/usr/bin:/bin", "PYTHON": sys.executable, "PIP_NO_INDEX": "1",
                                  "PIP_CONFIG_FILE": "/dev/null"}, timeout=600)
    assert install.returncode == 0, install.stdout[-2000:] + install.stderr[-2000:]
    assert "VERIFIED" in install.stdout
    packages = subprocess.run([str(prefix / "venv" / "bin" / "python"), "-m", "pip", "list"], capture_output=True, text=True).stdout
    assert "imuedge" in packages and "torch" not in packages
    unit = (prefix / "imuedge.service").read_text()
    assert f"ExecStart={prefix}/venv/bin/imuedge run --config {prefix}/runtime.yaml" in unit
    installed = yaml.safe_load((prefix / "runtime.yaml").read_text())
    assert installed["model"] == f"{prefix}/model" and installed["log"]["recording"].startswith(f"{prefix}/data/")
    assert (prefix / "data").is_dir() and "@SERVICE_USER@" not in unit
