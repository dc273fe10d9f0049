"""The import direction of the stages, read from the source (every import, at module level or inside a
function): core ← runtime, firmware_sim, train; train, firmware_sim ← export (its golden vectors are a simulated
flight); the application modules (imuedge.cli,
demo, live_session, live_bench) are imported by no stage. runtime/ and firmware_sim/ never import torch."""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
STAGE_FOLDERS = {"core": "core", "runtime": "runtime", "firmware_sim": "firmware_sim", "train": "train", "export": "export"}
ALLOWED = {  # stage → the imuedge packages it may import
    "core": {"core"},
    "runtime": {"core", "runtime"},
    "firmware_sim": {"core", "firmware_sim"},
    "train": {"core", "train"},
    "export": {"core", "train", "firmware_sim", "export"},  # firmware_sim: the golden vectors' simulated flight
}
NEVER_TORCH = {"core", "runtime", "firmware_sim"}
# inside train/: the recording readers and the evaluation serve `convert`, `baselines` and `sim stream --replay`,
# so they import neither torch nor the parts of train/ that do
TORCH_FREE_TRAIN_FOLDERS = ("train/datasets", "train/evaluation")
TORCH_FREE_TRAIN_MAY_IMPORT = ("imuedge.core", "imuedge.train.datasets", "imuedge.train.evaluation")


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
            if node.module == "imuedge":  # from imuedge import runtime
                found += [(node.lineno, f"imuedge.{a.name}") for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            found.append((node.lineno, "<relative>"))
    return found


def _violations(stage: str) -> list[str]:
    bad = []
    for path in sorted((REPO / STAGE_FOLDERS[stage]).rglob("*.py")):
        for line, module in _imports(path):
            where = f"{path.relative_to(REPO)}:{line} imports {module}"
            if module == "<relative>":
                bad.append(where + " (use absolute imuedge.* imports)")
            elif module.startswith("imuedge"):
                parts = module.split(".")
                target = parts[1] if len(parts) > 1 else "imuedge"
                if target not in ALLOWED[stage]:
                    bad.append(where)
            elif stage in NEVER_TORCH and module.split(".")[0] == "torch":
                bad.append(where + " (never torch here)")
    return bad


@pytest.mark.parametrize("stage", sorted(ALLOWED))
def test_a_stage_imports_only_the_packages_below_it(stage):
    assert _violations(stage) == []


def _torch_free_train_violations() -> list[str]:
    bad = []
    for folder in TORCH_FREE_TRAIN_FOLDERS:
        for path in sorted((REPO / folder).rglob("*.py")):
            for line, module in _imports(path):
                where = f"{path.relative_to(REPO)}:{line} imports {module}"
                if module.split(".")[0] == "torch":
                    bad.append(where + " (never torch here)")
                elif module.startswith("imuedge") and not module.startswith(TORCH_FREE_TRAIN_MAY_IMPORT):
                    bad.append(where)
    return bad


def test_the_recording_readers_and_the_evaluation_stay_torch_free():
    assert _torch_free_train_violations() == []


def test_the_checker_catches_an_import_pointing_up_the_stack(tmp_path, monkeypatch):
    """The rule above is not true by construction: a planted upward import is found."""
    (tmp_path / "core").mkdir()
    (tmp_path / "core" / "bad.py").write_text("def f():\n    from imuedge.runtime.vehicle_loop import VehicleLoop\n")
    monkeypatch.setattr(__import__(__name__), "REPO", tmp_path)
    assert _violations("core") == ["core/bad.py:2 imports imuedge.runtime.vehicle_loop"]
