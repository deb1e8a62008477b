"""Loading third-party URDFs, and one clear error line for every bad file."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import trimesh

import skeletons
from skeletons.__main__ import main
from skeletons.authoring import BUILDERS, MESH
from skeletons.skeleton import BUILTIN_DIR
from skeletons.urdf import PACKAGE_PATH_ENV


def _robot(body: str) -> str:
    return f'<?xml version="1.0"?>\n<robot name="r">\n{body}\n</robot>\n'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = "") -> str:
    limit = '<limit lower="-1" upper="1" effort="1" velocity="1"/>' if kind == "revolute" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{limit}{extra}</joint>')


def _links(*names: str, mesh: str | None = None) -> str:
    vis = f'<visual><geometry><mesh filename="{mesh}"/></geometry></visual>' if mesh else ""
    return "".join(f'<link name="{n}">{vis}</link>' for n in names)


GOOD = _robot(_links("a", "b") + _joint("j", "a", "b"))
BILLION_LAUGHS = ('<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
                  '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;"><!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">]>\n'
                  '<robot name="&c;"><link name="a"/><link name="b"/>' + _joint("j", "a", "b") + "</robot>")
EXTERNAL = ('<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/hostname">]>\n'
            '<robot name="r"><link name="&x;"/><link name="b"/>' + _joint("j", "&x;", "b") + "</robot>")
PARAMETER = ('<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY % p SYSTEM "http://127.0.0.1:9/x.dtd"> %p;]>\n'
             + GOOD.split("\n", 1)[1])

BAD = {
    "malformed": (_robot('<link name="a"><link name="b"/>' + _joint("j", "a", "b")), "malformed XML"),
    "entity-expansion": (BILLION_LAUGHS, "ENTITY declarations are not allowed"),
    "external-entity": (EXTERNAL, "ENTITY declarations are not allowed"),
    "parameter-entity": (PARAMETER, "ENTITY declarations are not allowed"),
    "missing-mesh": (_robot(_links("a", "b", mesh="meshes/nope.stl") + _joint("j", "a", "b")), "not found"),
    "cycle": (_robot(_links("r", "a", "b") + _joint("j1", "a", "b") + _joint("j2", "b", "a")), "joint cycle"),
    "two-parents": (_robot(_links("r", "a", "b") + _joint("j1", "r", "a") + _joint("j2", "r", "b") + _joint("j3", "b", "a")),
                    "two parents"),
    "unknown-link": (_robot(_links("a", "b") + _joint("j", "a", "c")), "unknown child link 'c'"),
    "no-movable-joint": (_robot(_links("a", "b") + _joint("j", "a", "b", "fixed")), "no movable joint"),
    "nan-origin": (GOOD.replace('xyz="0 0 0.1"', 'xyz="nan 0 0.1"'), "not finite"),
    "inf-limit": (GOOD.replace('upper="1"', 'upper="inf"'), "not finite"),
    "not-a-number": (GOOD.replace('lower="-1"', 'lower="minus one"'), "not a number"),
    "zero-axis": (GOOD.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>'), "zero axis"),
    "floating": (GOOD.replace('type="revolute"', 'type="floating"') + "", "supported"),
    "not-a-robot": ('<?xml version="1.0"?><sdf version="1.6"/>', "expected <robot>"),
}


def _assert_one_clear_line(path: Path, expected: str, capsys, **kw) -> None:
    with pytest.raises(skeletons.URDFError) as err:
        skeletons.load(path, **kw)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(str(path)) and expected in msg, msg
    args = ["check", str(path)] + (["--allow-outside"] if kw.get("allow_outside") else [])
    assert main(args) == 1
    out = capsys.readouterr()
    assert out.err.strip() == f"error: {msg}"


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_urdf_gives_one_clear_line(case: str, tmp_path: Path, capsys) -> None:
    text, expected = BAD[case]
    path = tmp_path / f"{case}.urdf"
    path.write_text(text)
    _assert_one_clear_line(path, expected, capsys)


def test_truncated_urdf_is_rejected_not_recovered(tmp_path: Path, capsys) -> None:
    text = (BUILTIN_DIR / "mouse.urdf").read_text()
    path = tmp_path / "mouse.urdf"
    path.write_text(text[: len(text) // 2])
    (tmp_path / "meshes").mkdir()
    shutil.copy(BUILTIN_DIR / MESH, tmp_path / MESH)
    _assert_one_clear_line(path, "malformed XML", capsys)


@pytest.mark.parametrize("how", ["absolute", "dotdot", "symlink"])
def test_mesh_outside_the_urdf_folder_is_refused_unless_allowed(how: str, tmp_path: Path, capsys) -> None:
    outside = tmp_path / "outside.stl"
    trimesh.creation.box((0.1, 0.1, 0.1)).export(outside)
    robot_dir = tmp_path / "robot"
    robot_dir.mkdir()
    ref = {"absolute": str(outside), "dotdot": "../outside.stl", "symlink": "inside.stl"}[how]
    if how == "symlink":
        os.symlink(outside, robot_dir / "inside.stl")
    path = robot_dir / "r.urdf"
    path.write_text(_robot(_links("a", "b", mesh=ref) + _joint("j", "a", "b")))
    _assert_one_clear_line(path, "outside the URDF's folder", capsys)
    assert skeletons.load(path, allow_outside=True).urdf.mesh_files[ref].resolve() == outside.resolve()


def test_third_party_package_urdf_loads_with_default_keypoints(third_party: Path) -> None:
    skel = skeletons.load(third_party)
    assert skel.sidecar.path is None
    assert {Path(p).suffix for p in skel.urdf.mesh_files.values()} == {".stl", ".obj", ".dae"}
    assert skel.dof_names == ("shoulder", "elbow", "extend", "grip")
    assert skel.keypoint_links == ("base", "upper", "fore", "slider", "wrist", "finger_l", "tool", "finger_r")
    assert skel.parents == (-1, 0, 1, 2, 3, 4, 5, 4)


@pytest.mark.parametrize("via", ["argument", "environment"])
def test_package_roots_from_option_or_environment(via: str, third_party: Path, tmp_path: Path, monkeypatch) -> None:
    elsewhere = tmp_path / "elsewhere" / "robot.urdf"
    elsewhere.parent.mkdir()
    shutil.copy(third_party, elsewhere)
    with pytest.raises(skeletons.URDFError, match="package 'toy_arm' not found"):
        skeletons.load(elsewhere)
    ws = third_party.parents[2]
    if via == "argument":
        skel = skeletons.load(elsewhere, package_dirs=(ws,))
    else:
        monkeypatch.setenv(PACKAGE_PATH_ENV, str(ws))
        skel = skeletons.load(elsewhere)
    assert len(skel.urdf.mesh_files) == 3


def test_sidecar_subset_and_keys_are_checked(tmp_path: Path) -> None:
    path = tmp_path / "r.urdf"
    path.write_text(GOOD)
    path.with_suffix(".yaml").write_text("keypoints: [a, b]\nsubsets: {tip: [c]}\n")
    with pytest.raises(skeletons.URDFError, match=r"r\.yaml: subset 'tip' names unknown keypoints \['c'\]"):
        skeletons.load(path)
    path.with_suffix(".yaml").write_text("keypoint: [a, b]\n")
    with pytest.raises(skeletons.URDFError, match=r"unknown keys \['keypoint'\]"):
        skeletons.load(path)
    path.with_suffix(".yaml").write_text("keypoints: {tip: b, base: a}\n")
    with pytest.raises(skeletons.URDFError, match="listed before its parent keypoint"):
        skeletons.load(path)


def test_builtin_skeletons_have_the_documented_structure() -> None:
    mouse, fish, hand = (skeletons.load(n) for n in skeletons.BUILTINS)
    assert mouse.parents == (-1, 0, 1, 2, 3) and fish.parents == tuple(range(-1, 20))
    assert hand.num_keypoints == 23 and len(hand.subsets["nyu14"]) == 14
    assert [hand.parents[t] for t in range(hand.num_keypoints)].count(0) == 7  # 2 wrist points + 5 fingers
    length = lambda s: float((s.home[0] - s.home[-1]).norm())  # noqa: E731
    assert 0.08 <= length(mouse) <= 0.10 and 0.03 <= length(fish) <= 0.04
    span = float((hand.home[hand.keypoints.index("middle_tip")] - hand.home[hand.keypoints.index("wrist_ulnar")]).norm())
    assert 0.17 <= span <= 0.21


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_committed_urdfs_are_the_authoring_output(name: str) -> None:
    assert (BUILTIN_DIR / f"{name}.urdf").read_text() == BUILDERS[name]()


def test_show_prints_tree_and_limits(capsys) -> None:
    assert main(["show", "hand"]) == 0
    out = capsys.readouterr().out
    assert "23 keypoints, 16 degrees of freedom" in out and "thumb_tip" in out
    assert "index_pip_flex" in out and "index_dip_flex" not in out  # mimic joints follow masters
