"""Safe URDF reading: strict XML, no entities, resolved and confined mesh paths, sound trees.

yourdfpy parses the robot description; this module decides what it is allowed to see. Every
problem raises :class:`URDFError` with one line naming the file and what was expected.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yourdfpy
from lxml import etree

PACKAGE_PATH_ENV = "DEEP_L2S_PACKAGE_PATH"
"""Environment variable: os.pathsep-separated folders in which ``package://NAME`` is looked up
(``ROS_PACKAGE_PATH`` is honoured too)."""

MOVABLE = ("revolute", "continuous", "prismatic")
SUPPORTED_JOINTS = ("fixed", *MOVABLE)
_NUMERIC_ATTRS = {"xyz", "rpy", "lower", "upper", "effort", "velocity", "multiplier", "offset",
                  "scale", "radius", "length", "size", "value", "ixx", "ixy", "ixz", "iyy",
                  "iyz", "izz"}
_ENTITY = re.compile(rb"<!(ENTITY|DOCTYPE)", re.IGNORECASE)


class URDFError(ValueError):
    """A URDF that cannot be used; the message is one line: ``FILE: problem``."""


@dataclass(frozen=True)
class MeshPolicy:
    """Where mesh files may come from.

    package_dirs: folders that hold packages (``package://NAME/...`` -> ``DIR/NAME/...``), tried
    before ``DEEP_L2S_PACKAGE_PATH`` / ``ROS_PACKAGE_PATH`` and the URDF's own ancestors.
    allow_outside: accept mesh files outside the URDF's folder and the package roots.
    """

    package_dirs: tuple[Path, ...] = ()
    allow_outside: bool = False


@dataclass
class ParsedURDF:
    """A checked URDF: the yourdfpy robot plus the mesh files each visual resolved to."""

    path: Path
    robot: yourdfpy.Robot
    mesh_files: dict[str, Path] = field(default_factory=dict)  # URDF filename -> file on disk


def _package_roots(policy: MeshPolicy) -> list[Path]:
    roots = list(policy.package_dirs)
    for var in (PACKAGE_PATH_ENV, "ROS_PACKAGE_PATH"):
        roots += [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]
    return roots


def _find_package(name: str, urdf_dir: Path, policy: MeshPolicy) -> Path | None:
    for root in _package_roots(policy):
        if (root / name).is_dir():
            return root / name
        if root.name == name and root.is_dir():
            return root
    for anc in (urdf_dir, *urdf_dir.parents):  # the usual layout: NAME/urdf/robot.urdf
        if anc.name == name:
            return anc
    return None


def _within(path: Path, roots: Sequence[Path]) -> bool:
    real = Path(os.path.realpath(path))
    return any(real.is_relative_to(os.path.realpath(r)) for r in roots)


def resolve_mesh(filename: str, urdf_path: Path, policy: MeshPolicy) -> Path:
    """Map a URDF mesh reference (``package://``, ``file://``, relative) to a confined file."""
    urdf_dir = urdf_path.parent
    allowed = [urdf_dir]
    if filename.startswith("package://"):
        name, _, rest = filename[len("package://"):].partition("/")
        pkg = _find_package(name, urdf_dir, policy)
        if pkg is None:
            raise URDFError(f"{urdf_path}: mesh {filename!r}: package {name!r} not found; pass "
                            f"package_dirs or set {PACKAGE_PATH_ENV}")
        target, allowed = pkg / rest, [pkg, urdf_dir]
    else:
        ref = filename[len("file://"):] if filename.startswith("file://") else filename
        target = Path(ref) if os.path.isabs(ref) else urdf_dir / ref
    if not policy.allow_outside and not _within(target, allowed):
        raise URDFError(f"{urdf_path}: mesh {filename!r} resolves to {os.path.realpath(target)}, "
                        "outside the URDF's folder and package roots (allow_outside=True to accept)")
    if not target.is_file():
        raise URDFError(f"{urdf_path}: mesh {filename!r} not found (looked for {target})")
    return target


def _read_xml(path: Path) -> etree._Element:
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise URDFError(f"{path}: cannot read: {e.strerror}") from None
    if _ENTITY.search(raw):
        raise URDFError(f"{path}: DOCTYPE or ENTITY declarations are not allowed in a URDF")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             huge_tree=False, recover=False, remove_blank_text=True)
    try:
        root = etree.fromstring(raw, parser=parser)
    except etree.XMLSyntaxError as e:
        raise URDFError(f"{path}: malformed XML: {e}") from None
    if root.tag != "robot":
        raise URDFError(f"{path}: root element is <{root.tag}>, expected <robot>")
    etree.strip_tags(root, etree.Comment)
    return root


def _check_numbers(path: Path, root: etree._Element) -> None:
    for el in root.iter():
        for key, value in el.attrib.items():
            if key not in _NUMERIC_ATTRS or (el.tag == "material"):
                continue
            try:
                nums = [float(v) for v in value.split()]
            except ValueError:
                raise URDFError(f"{path}: <{el.tag} {key}={value!r}> is not a number list") from None
            if not all(math.isfinite(v) for v in nums):
                raise URDFError(f"{path}: <{el.tag} {key}={value!r}> is not finite")


def _check_tree(path: Path, robot: yourdfpy.Robot) -> None:
    links = {link.name for link in robot.links}
    if not links:
        raise URDFError(f"{path}: no <link> elements")
    parent_of: dict[str, str] = {}
    for j in robot.joints:
        for role, name in (("parent", j.parent), ("child", j.child)):
            if name not in links:
                raise URDFError(f"{path}: joint {j.name!r} names unknown {role} link {name!r}")
        if j.type not in SUPPORTED_JOINTS:
            raise URDFError(f"{path}: joint {j.name!r} has type {j.type!r}; supported: "
                            f"{', '.join(SUPPORTED_JOINTS)}")
        if j.child in parent_of:
            raise URDFError(f"{path}: link {j.child!r} has two parents "
                            f"({parent_of[j.child]!r} and {j.parent!r})")
        parent_of[j.child] = j.parent
        if j.type in MOVABLE and j.axis is not None and not any(abs(a) > 0 for a in j.axis):
            raise URDFError(f"{path}: joint {j.name!r} has a zero axis")
    for start in parent_of:  # walking up from any link must end at a root
        seen, node = {start}, start
        while node in parent_of:
            node = parent_of[node]
            if node in seen:
                raise URDFError(f"{path}: joint cycle through link {node!r}")
            seen.add(node)
    roots = sorted(links - set(parent_of))
    if len(roots) != 1:
        raise URDFError(f"{path}: expected one root link, found {len(roots)}: {roots[:5]}")
    if not any(j.type in MOVABLE and j.mimic is None for j in robot.joints):
        raise URDFError(f"{path}: no movable joint (revolute, continuous or prismatic)")
    joints = {j.name for j in robot.joints}
    for j in robot.joints:
        if j.mimic is not None and j.mimic.joint not in joints:
            raise URDFError(f"{path}: joint {j.name!r} mimics unknown joint {j.mimic.joint!r}")


def parse(path: str | os.PathLike, policy: MeshPolicy = MeshPolicy()) -> ParsedURDF:
    """Read and check a URDF file; raises :class:`URDFError` with one clear line."""
    path = Path(path)
    if not path.is_file():
        raise URDFError(f"{path}: no such file")
    root = _read_xml(path)
    _check_numbers(path, root)
    try:
        robot = yourdfpy.URDF._parse_robot(xml_element=root)
    except Exception as e:  # yourdfpy raises bare errors on missing attributes
        raise URDFError(f"{path}: invalid URDF structure: {type(e).__name__}: {e}") from None
    _check_tree(path, robot)
    meshes: dict[str, Path] = {}
    for link in robot.links:
        for geom in [v.geometry for v in link.visuals] + [c.geometry for c in link.collisions]:
            if geom is not None and geom.mesh is not None and geom.mesh.filename not in meshes:
                meshes[geom.mesh.filename] = resolve_mesh(geom.mesh.filename, path, policy)
    return ParsedURDF(path=path, robot=robot, mesh_files=meshes)
