"""Defaults of a URDF without a sidecar: the camera frames it within the sensor's range; the written
starting sidecar describes the same skeleton; check says what is derived."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import skeletons
from skeletons.__main__ import main as skeletons_main
from skeletons.derive import SENSOR_RANGE_M, default_camera, default_cube_mm

CHAIN = """<?xml version="1.0"?>
<robot name="tall">
{links}
{joints}
</robot>
"""


def _chain(path: Path, height: float, n: int = 6) -> Path:
    """A standing chain ``height`` metres tall, capsule-ish links along z."""
    seg = height / n
    links = "\n".join(f'<link name="l{i}"><visual><origin xyz="0 0 {seg / 2}"/><geometry><cylinder radius="{seg / 6}" '
                      f'length="{seg}"/></geometry></visual></link>' for i in range(n + 1))
    joints = "\n".join(f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
                       f'<origin xyz="0 0 {seg}"/><axis xyz="0 1 0"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>'
                       for i in range(n))
    path.write_text(CHAIN.format(links=links, joints=joints))
    return path


def test_a_tall_urdf_is_framed_within_the_sensor_range(tmp_path: Path) -> None:
    skel = skeletons.load(_chain(tmp_path / "tall.urdf", 1.8))
    cam = default_camera(skel)
    assert cam.distance[1] <= SENSOR_RANGE_M[1] * 0.9  # was 4-5 m: beyond the 4 m range
    height_px = cam.fy * 1.8 / cam.distance[1]
    assert 0.4 * cam.height < height_px < cam.height  # still in the frame, and not a speck


def test_a_small_urdf_is_framed_to_forty_percent(tmp_path: Path) -> None:
    skel = skeletons.load(_chain(tmp_path / "small.urdf", 0.3))
    cam = default_camera(skel)
    extent = float((skel.home.max(0).values - skel.home.min(0).values).norm())
    mid = np.mean(cam.distance)
    assert abs(cam.fy * extent / mid / cam.height - 0.4) < 0.01
    assert default_cube_mm(skel) > 1000 * extent


def test_written_sidecar_describes_the_same_skeleton(third_party: Path, capsys) -> None:
    before = skeletons.load(third_party)
    assert skeletons_main(["check", str(third_party)]) == 0
    report = capsys.readouterr().out
    assert "no sidecar" in report and "keypoints (derived): 8" in report and "python -m skeletons sidecar" in report
    assert skeletons_main(["sidecar", str(third_party)]) == 0
    after = skeletons.load(third_party)  # now with toy_arm.yaml beside it
    assert after.sidecar.path == third_party.with_suffix(".yaml")
    assert after.keypoints == before.keypoints and after.parents == before.parents
    assert np.allclose(after.sidecar.camera.distance, default_camera(before).distance, atol=1e-3)
    assert abs(after.sidecar.cube_mm - default_cube_mm(before)) < 0.1
    assert skeletons_main(["sidecar", str(third_party)]) == 1  # never overwrites without --force
    assert skeletons_main(["check", str(third_party)]) == 0
    assert "keypoints (sidecar): 8" in capsys.readouterr().out
