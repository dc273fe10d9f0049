"""YAML → dataclass configs: unknown keys, missing keys and wrong types are errors that name the key."""

from dataclasses import dataclass, field

import pytest

from imuedge.core.config import config_to_dict, load_config
from imuedge.core.errors import ConfigError


@dataclass
class Optim:
    lr: float = 0.01
    weight_decay: float = 0.1


@dataclass
class Run:
    name: str
    epochs: int = 10
    scales: list[int] = field(default_factory=lambda: [16, 32])
    optim: Optim = field(default_factory=Optim)


def _write(tmp_path, text):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def test_values_map_onto_nested_dataclasses_and_round_trip(tmp_path):
    cfg = load_config(_write(tmp_path, "name: ugdn\nepochs: 3\noptim:\n  lr: 1\n"), Run)
    assert cfg.optim.lr == 1.0 and isinstance(cfg.optim.lr, float) and cfg.optim.weight_decay == 0.1
    assert config_to_dict(cfg) == {"name": "ugdn", "epochs": 3, "scales": [16, 32], "optim": {"lr": 1.0, "weight_decay": 0.1}}


def test_misspelled_key_is_an_error_naming_it(tmp_path):
    with pytest.raises(ConfigError, match=r"c.yaml.optim: unknown key\(s\) \['lr_rate'\]"):
        load_config(_write(tmp_path, "name: x\noptim:\n  lr_rate: 0.1\n"), Run)


def test_missing_required_key_and_wrong_type_are_errors(tmp_path):
    with pytest.raises(ConfigError, match="required key 'name' is missing"):
        load_config(_write(tmp_path, "epochs: 3\n"), Run)
    with pytest.raises(ConfigError, match=r"c.yaml.epochs: expected int, got 'three'"):
        load_config(_write(tmp_path, "name: x\nepochs: three\n"), Run)
    with pytest.raises(ConfigError, match=r"scales\[1\]: expected int"):
        load_config(_write(tmp_path, "name: x\nscales: [16, 3.5]\n"), Run)
