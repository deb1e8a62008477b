"""The strict training configuration: every rule of the loader, checked on the values a user types."""

from __future__ import annotations

import dataclasses
import json

import pytest

from train.__main__ import main as train_main
from train.config import ConfigError, TrainConfig, from_dict, resolve


@pytest.mark.parametrize("override,message", [
    ("steps=1.7", "steps=1.7: expected an integer"),
    ("steps=-5", "steps=-5: expected a value greater than 0"),
    ("batch=0", "batch=0: expected a value greater than 0"),
    ("floor_band=[1,2,3]", "floor_band=[1, 2, 3]: expected at most 2 items, got 3"),
    ("floor_band=[x,y]", "floor_band=['x', 'y']: expected a number"),
    ("floor_band=[60,4]", "floor_band=[60.0, 4.0]: expected [lo, hi] mm above the floor with lo < hi"),
    ("seq.rollin=dagr", "seq.rollin='dagr': expected 'learned', 'reference' or 'dagger'"),
    ("seq.beta=1.5", "seq.beta=1.5: expected a value less than or equal to 1"),
    ("seq.ablation=ture", "seq.ablation='ture': expected true or false"),
    ("net.fc=[256, 12.5]", "net.fc=[256, 12.5]: expected an integer"),
    ("lr=nan", "lr='nan': expected a finite number"),
    ("stepz=5", "unknown key 'stepz'; expected one of ['object'"),
    ("seq.patchh=0.5", "unknown key 'seq.patchh'; expected one of ['net', 'input_px', 'patch'"),
    ("net.layers=[{out: 8, k: 3, strid: 2}]", "unknown key 'net.layers.0.strid'; expected one of ['out', 'k', 'stride'"),
    ("steps", "override 'steps': expected key=value"),
])
def test_bad_overrides_are_one_line_errors(override: str, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        resolve("mouse", "para", "fast", [override])
    text = str(err.value)
    assert message in text and "\n" not in text
    assert text.startswith("preset fast: ") or override == "steps"


def test_unknown_method_and_preset_are_refused() -> None:
    with pytest.raises(ConfigError, match="method='paraa': expected 'baseline', 'deepprior', 'para', 'para-dof' or 'seq'"):
        resolve("mouse", "paraa", "fast")
    with pytest.raises(ConfigError, match=r"no such preset; expected one of \['fast', 'paper', 'tiny'\]"):
        resolve("mouse", "para", "fastest")


def test_values_keep_their_types() -> None:
    cfg = resolve("mouse", "seq", "fast", ["steps=300", "lr=1e-3", "floor_band=[2, 50]", "seq.rollin=dagger", "augment.rotate=0"])
    assert cfg.steps == 300 and type(cfg.steps) is int
    assert cfg.floor_band == (2.0, 50.0) and isinstance(cfg.floor_band, tuple)
    assert cfg.seq.rollin == "dagger" and cfg.augment.rotate == 0.0
    assert all(type(x) is int for x in cfg.net.fc)


def test_saved_config_round_trips_and_is_checked_too() -> None:
    cfg = resolve("hand", "seq", "tiny", ["steps=7"])
    raw = json.loads(json.dumps(cfg.to_dict()))  # what config.json holds
    assert from_dict(raw, "config.json") == cfg
    with pytest.raises(ConfigError, match="config.json: batch=-1: expected a value greater than 0"):
        from_dict({**raw, "batch": -1}, "config.json")


def test_defaults_are_valid() -> None:
    assert from_dict({}, "defaults") == TrainConfig()
    assert dataclasses.asdict(from_dict({}, "x")) == TrainConfig().to_dict()


def test_cli_refuses_before_reading_data(tmp_path, capsys) -> None:
    # the data folder does not exist: a config error must come first, as one line
    code = train_main(["--object", "mouse", "--method", "para", "--preset", "tiny", f"data={tmp_path}/none", "steps=-5", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 1 and err == "error: preset tiny: steps=-5: expected a value greater than 0"


def test_seq_refuses_torchrun_before_reading_data(monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setenv("WORLD_SIZE", "2")
    code = train_main(["--object", "mouse", "--method", "seq", "--preset", "tiny", f"data={tmp_path}/none", "--quiet"])
    assert code == 1 and "not under torchrun (WORLD_SIZE=2)" in capsys.readouterr().err


@pytest.mark.parametrize("override,message", [
    ("members=1.7", "detector settings: members=1.7: expected an integer"),  # the old parser truncated it to 1
    ("depth_head=2", "detector settings: depth_head=2: expected true or false"),  # ... and took it for true
    ("width=abc", "detector settings: width='abc': expected an integer"),
    ("local=far", "detector settings: local='far': expected 'farthest' or 'closing'"),
    ("threshold=2", "detector settings: threshold=2: expected a value less than or equal to 1"),
    ("shift=[0.1]", "detector settings: shift=[0.1]: expected"),
    ("widht=24", "unknown key 'widht'; expected one of ['object'"),
])
def test_detector_settings_go_through_the_strict_loader(override: str, message: str) -> None:
    from train.detector import config_for

    with pytest.raises(ConfigError) as err:
        config_for("mouse", [override])
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("override,message", [
    ("members=2.5", "verifier settings: members=2.5: expected an integer"),
    ("void=1.5", "verifier settings: void=1.5: expected a value less than or equal to 1"),
    ("view=side", "verifier settings: view='side': expected 'top' or 'front'"),
    ("stpes=100", "unknown key 'stpes'; expected one of ['object'"),
])
def test_verifier_settings_go_through_the_strict_loader(override: str, message: str) -> None:
    from train.verifier import config_for

    with pytest.raises(ConfigError) as err:
        config_for("mouse", 150.0, "top", [override])
    assert message in str(err.value) and "\n" not in str(err.value)


def test_detector_and_verifier_settings_keep_their_types() -> None:
    from train.detector import config_for as detector_config
    from train.verifier import config_for as verifier_config

    det = detector_config("fish", ["shift=[-0.2, 0.2]", "members=2", "lr=1"])
    assert (det.depth_head, det.shift, det.members, det.lr, det.view) == (True, (-0.2, 0.2), 2, 1.0, "top")
    ver = verifier_config("hand", 300.0, "front", ["width=24", "steps=5000"])
    assert (ver.members, ver.width, ver.steps) == (2, 24, 5000)


def test_each_objects_detection_settings_come_from_detection_yaml() -> None:
    """The file's sections, read with yaml on their own, are what the configs hold; overrides go on top; a custom
    skeleton takes the dataclasses' defaults."""
    from pathlib import Path

    import yaml

    import train
    from train.detector import DetectorConfig
    from train.detector import config_for as detector_config
    from train.verifier import VerifierConfig
    from train.verifier import config_for as verifier_config

    table = yaml.safe_load((Path(train.__file__).parent / "detection.yaml").read_text())
    for obj in ("mouse", "fish", "hand"):
        det, ver = detector_config(obj), verifier_config(obj, 100.0, "top")
        for key, value in (table[obj].get("detector") or {}).items():
            assert getattr(det, key) == value, (obj, key)
        for key, value in (table[obj].get("verifier") or {}).items():
            assert getattr(ver, key) == value, (obj, key)
    assert detector_config("mouse").members == 2 and detector_config("mouse", ["members=1"]).members == 1
    assert verifier_config("mouse", 150.0, "top").steps == 10000 and verifier_config("mouse", 150.0, "top", ["steps=10"]).steps == 10
    assert verifier_config("gripper_arm", 150.0, "front") == VerifierConfig(object="gripper_arm", cube_mm=150.0, view="front")
    assert DetectorConfig().members == 1 and DetectorConfig().frames == 0 and VerifierConfig().steps == 3000  # their own defaults
