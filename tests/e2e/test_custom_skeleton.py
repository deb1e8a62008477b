"""A URDF the test writes itself (package:// meshes, no sidecar) to a trained, evaluated, exported
estimator through the user's commands; names come from the robot name; moved and changed URDFs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import skeletons
from infer.__main__ import main as infer_main
from synth.__main__ import main as synth_main
from tests.conftest import write_third_party
from train.__main__ import main as train_main
from train.run import RunError, load_model


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("custom")
    urdf = write_third_party(root / "ws")
    data, runs = root / "data", root / "runs"
    for split, n, extra in (("train", 160, []), ("val", 32, []), ("test", 24, []), ("test_full", 4, ["full_frame=true"])):
        assert synth_main(["--object", str(urdf), "--split", split, "--n", str(n), "--out", str(data / "gripper_arm" / split),
                           "--workers", "1", "--quiet", "crop_px=48", f"shard_size={n}", *extra]) == 0
    for method in ("baseline", "para", "seq"):
        assert train_main(["--object", str(urdf), "--method", method, "--preset", "tiny", "--quiet",
                           f"data={data}", f"runs={runs}", "steps=40"]) == 0
    return urdf, root


def test_names_come_from_the_robot_name(trained) -> None:
    urdf, root = trained
    assert sorted(p.name for p in (root / "runs" / "gripper_arm").iterdir()) == ["baseline-tiny", "para-tiny", "seq-tiny"]
    meta = json.loads((root / "runs" / "gripper_arm" / "para-tiny" / "meta.json").read_text())
    assert meta["urdf"] == str(urdf.resolve()) and meta["skeleton_sha256"] == skeletons.load(urdf).sha256()
    config = json.loads((root / "runs" / "gripper_arm" / "para-tiny" / "config.json").read_text())
    assert config["object"] == "gripper_arm" and config["urdf"] == str(urdf.resolve())
    assert config["floor_band"] is None and config["gate_mm"] == 0.0  # front view, no sidecar: the nearest half cube


def test_eval_and_export_run_end_to_end(trained, capsys) -> None:
    urdf, root = trained
    out = root / "reports"
    assert infer_main(["eval", "--object", str(urdf), "--preset", "tiny", "--runs", str(root / "runs"),
                       "--data", str(root / "data"), "--out", str(out)]) == 0
    res = json.loads((out / "gripper_arm" / "results.json").read_text())
    assert set(res["methods"]) == {"baseline", "para", "seq"} and res["test_frames"] == 24
    cube = json.loads((root / "runs" / "gripper_arm" / "para-tiny" / "meta.json").read_text())["cube_mm"]
    for r in res["methods"].values():  # a trained net is closer than the cube's half-diagonal
        assert 0 < r["sets"]["all"]["mean_mm"] < cube * np.sqrt(3) / 2
    onnx = root / "seq.onnx"
    capsys.readouterr()
    assert infer_main(["export", "--object", str(urdf), "--method", "seq", "--preset", "tiny", "--runs", str(root / "runs"),
                       "--onnx", str(onnx)]) == 0
    assert json.loads(capsys.readouterr().out)["max_abs_diff"] < 1e-4 and onnx.stat().st_size > 1000


def test_a_moved_urdf_loads_by_checksum_and_a_changed_one_is_refused(trained, tmp_path: Path) -> None:
    urdf, root = trained
    run = root / "runs" / "gripper_arm" / "para-tiny"
    moved = tmp_path / "elsewhere"
    shutil.copytree(urdf.parents[1], moved / "toy_arm")  # the package, on "another machine"
    original = urdf.parents[1].with_name("toy_arm_away")
    urdf.parents[1].rename(original)
    try:
        with pytest.raises(RunError, match="not found; pass --package-dir"):
            load_model(run)
        _, skel, _, _ = load_model(run, package_dirs=(str(moved),))
        assert skel.name == "gripper_arm" and skel.urdf_path.is_relative_to(moved)
        changed = moved / "toy_arm" / "urdf" / "toy_arm.urdf"
        changed.write_text(changed.read_text().replace('upper="1.5"', 'upper="1.4"'))
        with pytest.raises(RunError, match="differs from the URDF the run was trained on"):
            load_model(run, package_dirs=(str(moved),))
    finally:
        original.rename(urdf.parents[1])


def test_a_urdf_named_like_a_builtin_is_namespaced(tmp_path: Path) -> None:
    src = skeletons.load("mouse").urdf_path
    copy = tmp_path / "mymouse.urdf"
    shutil.copy(src, copy)
    (tmp_path / "meshes").mkdir()
    for mesh in (src.parent / "meshes").iterdir():
        shutil.copy(mesh, tmp_path / "meshes" / mesh.name)
    assert skeletons.load(copy).name == "urdf-mouse" and skeletons.load("mouse").name == "mouse"
