"""Model cards: every shipped directory's ``README.md`` is what its manifest says, the README's table of shipped
directories is built from them, and a checkpoint trained from a changed checkout is said to be one."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

from imuedge.export.model_card import model_card, shipped_table, what_it_ships

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO / "models"


def test_every_shipped_directory_has_its_card_and_the_readme_has_their_table():
    directories = sorted(MODELS.glob("*/onnx"))
    assert len(directories) >= 7
    for directory in directories:
        assert (directory / "README.md").read_text() == model_card(directory), directory
    readme = (REPO / "README.md").read_text()
    table = re.search(r"<!-- shipped-models:begin -->\n(.*?)\n<!-- shipped-models:end -->", readme, re.S).group(1)
    assert table == shipped_table(MODELS), "README's table: python -m imuedge.export.model_card models"


def test_a_card_names_the_pipeline_not_only_the_checkpoints_family():
    manifest = json.loads((MODELS / "ugdn_broad" / "onnx" / "manifest.json").read_text())
    assert manifest["model_kind"] == "gyro_calibration" and manifest["learned"]["identity"]
    ships = what_it_ships(manifest)
    assert ships.startswith("`vqf_9d`: an identity step") and "VQF 9D" in ships and "UGDN" not in ships


def test_a_checkpoint_trained_from_a_changed_checkout_is_said_to_be(tmp_path):
    directory = tmp_path / "onnx"
    shutil.copytree(MODELS / "ugdn_sim_auv" / "onnx", directory)
    manifest = json.loads((directory / "manifest.json").read_text())
    manifest["source_checkpoint"]["git_commit"] = "0123456789abcdef+dirty"
    (directory / "manifest.json").write_text(json.dumps(manifest))
    assert "**with uncommitted changes**" in model_card(directory)
    manifest["source_checkpoint"]["git_commit"] = "0123456789abcdef"
    (directory / "manifest.json").write_text(json.dumps(manifest))
    assert "uncommitted" not in model_card(directory)
