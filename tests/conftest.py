"""Shared fixtures: a third-party-style URDF package built on the fly."""

from __future__ import annotations

from pathlib import Path

import pytest
import trimesh

THIRD_PARTY = """<?xml version="1.0"?>
<robot name="gripper_arm">
  <link name="base">
    <visual><geometry><mesh filename="package://toy_arm/meshes/base.stl"/></geometry></visual>
  </link>
  <link name="upper">
    <visual><origin xyz="0 0 0.1"/><geometry><mesh filename="package://toy_arm/meshes/upper.obj"/></geometry></visual>
  </link>
  <link name="fore">
    <visual><origin xyz="0 0 0.08"/><geometry><mesh filename="package://toy_arm/meshes/fore.dae"/></geometry></visual>
  </link>
  <link name="slider"><visual><geometry><box size="0.04 0.04 0.02"/></geometry></visual></link>
  <link name="wrist"><visual><geometry><sphere radius="0.02"/></geometry></visual></link>
  <link name="finger_l"><visual><origin xyz="0 0 0.02"/>
    <geometry><cylinder radius="0.005" length="0.04"/></geometry></visual></link>
  <link name="finger_r"><visual><origin xyz="0 0 0.02"/>
    <geometry><cylinder radius="0.005" length="0.04"/></geometry></visual></link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.05" rpy="0.1 -0.2 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0.01 0 0.2" rpy="0 0.4 0"/><axis xyz="1 1 0"/>
  </joint>
  <joint name="extend" type="prismatic">
    <parent link="fore"/><child link="slider"/>
    <origin xyz="0 0 0.16"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <joint name="wrist_fixed" type="fixed">
    <parent link="slider"/><child link="wrist"/><origin xyz="0 0.01 0.03" rpy="0.3 0 0"/>
  </joint>
  <joint name="grip" type="revolute">
    <parent link="wrist"/><child link="finger_l"/>
    <origin xyz="0.015 0 0.02"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.6" effort="1" velocity="1"/>
  </joint>
  <joint name="grip_mirror" type="revolute">
    <parent link="wrist"/><child link="finger_r"/>
    <origin xyz="-0.015 0 0.02"/><axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0" effort="1" velocity="1"/>
    <mimic joint="grip" multiplier="-1" offset="0"/>
  </joint>
  <joint name="tool_fixed" type="fixed">
    <parent link="finger_l"/><child link="tool"/><origin xyz="0 0 0.04"/>
  </joint>
</robot>
"""


def write_third_party(root: Path, mimic: bool = True) -> Path:
    """A ROS-style package ``root/toy_arm`` with STL, OBJ and DAE meshes; returns the URDF path."""
    pkg = root / "toy_arm"
    (pkg / "meshes").mkdir(parents=True, exist_ok=True)
    (pkg / "urdf").mkdir(exist_ok=True)
    trimesh.creation.cylinder(radius=0.05, height=0.05).export(pkg / "meshes" / "base.stl")
    trimesh.creation.capsule(height=0.15, radius=0.03).export(pkg / "meshes" / "upper.obj")
    trimesh.creation.box((0.04, 0.04, 0.14)).export(pkg / "meshes" / "fore.dae")
    text = THIRD_PARTY if mimic else THIRD_PARTY.replace('    <mimic joint="grip" multiplier="-1" offset="0"/>\n', "")
    path = pkg / "urdf" / "toy_arm.urdf"
    path.write_text(text)
    return path


@pytest.fixture
def third_party(tmp_path: Path) -> Path:
    """Path of a third-party-style URDF (package:// meshes, prismatic and mimic joints, no sidecar)."""
    return write_third_party(tmp_path / "ws")


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory) -> Path:
    """A small mouse data set: <root>/mouse/{train,val,test,test_full} (crop 48 px, headings within
    +-45 degrees, 320 + 64 + 32 samples, 6 full frames). The crops have the plain cage background (a
    tiny net learns them in seconds); the full frames are lab arenas."""
    import skeletons
    from synth.generate import Job, generate
    from synth.settings import settings_for

    root = tmp_path_factory.mktemp("data")
    cage = ["background.kind=cage", "background.walls=0.5", "background.wall_distance=[0.03, 0.1]"]
    settings = settings_for(skeletons.load("mouse"), ["crop_px=48", "shard_size=160", "placement.yaw=90", *cage])
    for split, n in (("train", 320), ("val", 64), ("test", 32)):
        generate(Job("mouse", settings, split, n, root / "mouse" / split), workers=1, progress=False)
    full = settings_for(skeletons.load("mouse"), ["crop_px=48", "shard_size=6", "placement.yaw=90", "full_frame=true",
                                                  "frames.background=true"])
    generate(Job("mouse", full, "test_full", 6, root / "mouse" / "test_full"), workers=1, progress=False)
    return root
