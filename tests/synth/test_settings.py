"""The strict generator settings: bad values are refused before any worker starts."""

from __future__ import annotations

from pathlib import Path

import pytest

import skeletons
from skeletons.config import ConfigError
from synth.__main__ import main as synth_main
from synth.settings import SynthSettings, settings_for, settings_from_dict


@pytest.mark.parametrize("override,message", [
    ("full_frame=ture", "full_frame='ture': expected true or false"),
    ("crop_px=96.9", "crop_px=96.9: expected an integer"),
    ("crop_px=0", "crop_px=0: expected a value greater than 0"),
    ("noise.model=tofu", "noise.model='tofu': expected 'structured_light'"),
    ("background.kind=cagee", "background.kind='cagee': expected 'none', 'cage'"),
    ("camera.view=side", "camera.view='side': expected 'top' or 'front'"),
    ("scale=[1.2, 0.8]", "scale=[1.2, 0.8]: expected [lo, hi] with lo <= hi"),
    ("noise.range=[4, 0.3]", "noise.range=[4.0, 0.3]: expected [lo, hi] with lo < hi"),
    ("pose.uniform=2", "pose.uniform=2: expected a value less than or equal to 1"),
    ("noise.axial=[0.001, 0.002]", "noise.axial=[0.001, 0.002]: expected"),
    ("backgrond.kind=cage", "unknown key 'backgrond'; expected one of"),
])
def test_bad_settings_are_one_line_errors(override: str, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        settings_for(skeletons.load("mouse"), [override])
    text = str(err.value)
    assert message in text and "\n" not in text and "mouse.yaml synth settings: " in text


def test_values_keep_their_types() -> None:
    s = settings_for(skeletons.load("mouse"), ["crop_px=96", "full_frame=true", "noise.model=none", "scale=[0.9, 1.0]"])
    assert s.crop_px == 96 and type(s.crop_px) is int and s.full_frame is True and s.noise.model == "none"
    assert s.scale == (0.9, 1.0) and s.camera.view == "top"
    assert settings_from_dict(s.to_dict(), "manifest") == s  # a manifest's settings round-trip


def test_manifest_settings_are_checked() -> None:
    raw = SynthSettings().to_dict()
    raw["noise"]["model"] = "laser"
    with pytest.raises(ConfigError, match="manifest.json: noise.model='laser'"):
        settings_from_dict(raw, "manifest.json")


@pytest.mark.parametrize("argv,message", [
    (["--n", "-3"], "--n -3: expected a positive number of samples"),
    (["--n", "4", "noise.model=tof_"], "noise.model='tof_'"),
    (["--n", "4", "full_frame=ture"], "full_frame='ture': expected true or false"),
])
def test_cli_refuses_before_rendering(tmp_path: Path, capsys, argv: list[str], message: str) -> None:
    out = tmp_path / "split"
    try:
        code = synth_main(["--object", "mouse", "--out", str(out), "--quiet", *argv])
    except SystemExit as e:  # argparse's own refusal (exit 2)
        code = e.code
    err = capsys.readouterr().err
    assert code != 0 and message in err and not out.exists()


def test_synth_all_sets_a_train_only_setting_on_train_alone() -> None:
    """``synth all --train-set frames.partial=0.1``: train learns from bodies partly out of view, while val and the
    crop test split keep none, and test_full keeps its own mix; every split keeps its shard size."""
    from synth.__main__ import FULL_MIX, plan_all

    skel = skeletons.load("mouse")
    plain, partial = plan_all("mouse", "small"), plan_all("mouse", "small", ["frames.partial=0.1"])
    assert [(s, n) for s, n, _ in plain] == [(s, n) for s, n, _ in partial]
    for (split, _, a), (_, _, b) in zip(plain, partial, strict=True):
        got = settings_for(skel, b).frames.partial
        assert got == (0.1 if split in ("train", "test_full") else 0.0), (split, got)
        assert b == (a + ["frames.partial=0.1"] if split == "train" else a) and a[0].startswith("shard_size=")
    assert "frames.partial=0.1" in FULL_MIX  # test_full's own share
