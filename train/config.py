"""Training configuration: frozen dataclasses, YAML presets, typed ``key=value`` overrides.

A preset file (``train/presets/<name>.yaml``) has a ``default`` section and optional per-object
sections (tuning only). The annotations are the schema (:mod:`skeletons.config` validates them);
the resolved config is saved with every run, and a run rebuilds its networks from it alone.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

import skeletons
from skeletons.config import (
    STRICT,
    Bool,
    ConfigError,
    Fraction,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    load,
    merge,
    parse_overrides,
)
from skeletons.skeleton import is_urdf_path

__all__ = ["ConfigError", "TrainConfig", "resolve", "from_dict", "load_preset", "parse_overrides"]

PRESET_DIR = Path(__file__).resolve().parent / "presets"
# The methods' names; train.methods holds the table (label, colour, network, trainer) of each.
MethodName = Literal["baseline", "deepprior", "para", "para-dof", "seq"]
RollIn = Literal["learned", "reference", "dagger"]


@dataclass(frozen=True)
class Layer:
    """A conv layer: ``out`` channels, ``k`` x ``k`` kernel, ``stride``; then max-pool ``pool``
    (kernel) with ``pool_stride`` when pool > 0; ReLU after it (the paper's Tables 2-4 order)."""

    __pydantic_config__ = STRICT
    out: PositiveInt
    k: PositiveInt
    stride: PositiveInt = 1
    pool: NonNegativeInt = 0
    pool_stride: PositiveInt = 2


@dataclass(frozen=True)
class NetSpec:
    """A CNN: conv ``layers``, then fully connected ``fc`` hidden sizes (ReLU), then a linear head.
    ``alexnet: true`` uses AlexNet's feature extractor instead of ``layers``."""

    __pydantic_config__ = STRICT
    layers: tuple[Layer, ...] = (Layer(16, 5, 2), Layer(32, 3, 2), Layer(64, 3, 2))
    fc: tuple[PositiveInt, ...] = (256, 128)
    alexnet: Bool = False


@dataclass(frozen=True)
class Augment:
    """In-plane rotation (degrees, uniform +-), scale (uniform +-fraction), shift (fraction of cube)."""

    __pydantic_config__ = STRICT
    rotate: NonNegativeFloat = 30.0
    scale: Fraction = 0.1
    shift: Fraction = 0.05


@dataclass(frozen=True)
class SeqConfig:
    """deep-L2S-seq: local patch of ``patch`` x cube around the parent's estimate, resized to
    ``input_px``; roll-in ``learned`` (stages < t as trained), ``reference`` (ground truth) or
    ``dagger`` (learned with probability ``beta`` per sample); ``noise`` (cube fraction) perturbs
    the initial state while training; ``ablation`` also trains the other roll-ins briefly;
    ``motion_scale`` scales a stage's raw output into its motion.

    ``upsample`` (odd): seq's input is the cube cropped at ``upsample`` x para's ``input_px``, and
    para sees its every ``upsample``-th pixel, the very pixels of its own crop; the stages cut
    their patches from the fine crop, so a patch shows more than the global crop did.
    ``root_anchor``: the root stage's patch is centred on para's root keypoint (``estimate``) or
    on the crop centre (``centre``, where the root keypoint may lie outside it). ``sweeps``: after the
    first pass down the tree, a second one with stages of its own, trained on the first one's states."""

    __pydantic_config__ = STRICT
    net: NetSpec = field(default_factory=lambda: NetSpec((Layer(16, 3, 2), Layer(32, 3, 2)), (128,)))
    input_px: PositiveInt = 32
    patch: PositiveFloat = 0.5
    steps: PositiveInt = 300
    rollin: RollIn = "learned"
    beta: Fraction = 0.5
    noise: NonNegativeFloat = 0.0
    ablation: Bool = True
    ablation_steps: PositiveInt = 100
    motion_scale: PositiveFloat = 0.1  # a stage's raw output x this is its motion (then tanh-bounded)
    upsample: PositiveInt = 1
    root_anchor: Literal["estimate", "centre"] = "centre"  # a run saved without it had the centre
    sweeps: PositiveInt = 1  # passes down the tree, each with stages of its own trained on the states the last one left

    def __post_init__(self) -> None:
        if self.upsample % 2 == 0:
            raise ValueError(f"seq.upsample={self.upsample}: expected an odd factor (1, 3, 5), so that para's "
                             "pixels are the fine crop's centre pixels")


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run needs; ``object`` and ``method`` pick the data and the network."""

    __pydantic_config__ = STRICT
    object: str = "mouse"  # the skeleton's name: data/<object>/, runs/<object>/
    urdf: str = ""  # a custom skeleton's URDF (empty: the built-in ``object``)
    package_dirs: tuple[str, ...] = ()  # where its package:// meshes live
    method: MethodName = "para"
    preset: str = "fast"
    data: str = "data"
    runs: str = "runs"
    run_name: str = ""
    input_px: PositiveInt = 64
    net: NetSpec = field(default_factory=NetSpec)
    gate_mm: NonNegativeFloat = 0.0  # object points: depth within nearest + gate (0: half the cube) ...
    floor_band: tuple[NonNegativeFloat, PositiveFloat] | None = None  # ... or (lo, hi) mm above the fitted floor plane
    # Deep Prior's bottleneck, capped below 3T (train.models.bottleneck_size). Mouse val (4000 train with arenas,
    # 3000 steps): k=5 12.22 mm, 8 10.33, 10 10.22, 14 9.92: the widest bottleneck wins, so 30 (14 for the mouse).
    pca_k: PositiveInt = 30
    # para's raw outputs x this are its twists (zero: the home pose at initialisation). Under Adam it sets how
    # fast the head moves joints: mouse val 6.29 mm at 0.1, 5.74 at 1.0, 5.80 at 3.0 (6k steps; baseline 5.66); fish (table data,
    # seed 0, at 4e12047) 2.55 at 0.5, 2.45 at 1.0, 2.51 at 2.0.
    twist_scale: PositiveFloat = 1.0
    root_rotation_scale: PositiveFloat = 1.0  # the root's rotation may be a half turn
    root_rotation: Literal["twist", "6d"] = "twist"  # para's root: a twist, or a 6D rotation and a translation
    para_root: Literal["first", "centre"] = "first"  # para's twists compose from keypoint 0 or from the tree's centre
    batch: PositiveInt = 64
    lr: PositiveFloat = 1e-3
    weight_decay: NonNegativeFloat = 1e-5
    steps: PositiveInt = 2000
    eval_every: PositiveInt = 250
    val_samples: PositiveInt = 500
    augment: Augment = field(default_factory=Augment)
    seq: SeqConfig = field(default_factory=SeqConfig)
    seed: NonNegativeInt = 0
    threads: PositiveInt = 2

    def __post_init__(self) -> None:
        if self.floor_band is not None and not self.floor_band[0] < self.floor_band[1]:
            raise ValueError(f"floor_band={list(self.floor_band)}: expected [lo, hi] mm above the floor with lo < hi")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def model_px(self) -> int:
        """The side of the crop the method's network takes: seq's fine crop, else ``input_px``."""
        return self.input_px * (self.seq.upsample if self.method == "seq" else 1)


def load_preset(name: str, obj: str) -> dict[str, Any]:
    """The ``default`` section of a preset merged with the object's section (if any)."""
    path = PRESET_DIR / f"{name}.yaml"
    if not path.is_file():
        names = sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))
        raise ConfigError(f"{path}: no such preset; expected one of {names}")
    raw = yaml.safe_load(path.read_text()) or {}
    return merge(raw.get("default", {}), raw.get(obj, {}))


def load_skeleton(cfg: TrainConfig) -> skeletons.Skeleton:
    """The skeleton a config trains: the built-in ``object`` or its ``urdf``."""
    return skeletons.load(cfg.urdf or cfg.object, package_dirs=cfg.package_dirs)


def crop_defaults(skel: skeletons.Skeleton) -> dict[str, Any]:
    """Which pixels are the object, from the sidecar's ``crop`` section; without one, a top view keeps
    the points up to half the cube above the floor and a front view the nearest half cube."""
    if skel.sidecar.crop is not None:
        return {"floor_band": skel.sidecar.crop.floor_band, "gate_mm": skel.sidecar.crop.gate_mm}
    camera = skel.sidecar.camera
    if camera is not None and camera.view == "top":
        from synth.settings import settings_for

        return {"floor_band": (3.0, settings_for(skel).cube_mm / 2), "gate_mm": 0.0}
    return {"floor_band": None, "gate_mm": 0.0}


def resolve(obj: str, method: str, preset: str = "fast", overrides: list[str] | tuple[str, ...] = (),
            package_dirs: tuple[str, ...] = ()) -> TrainConfig:
    """Defaults <- preset (default, then the object's tuning section) <- the skeleton's crop settings
    <- overrides; validated before anything runs. ``obj``: a built-in name or a URDF path."""
    skel = skeletons.load(obj, package_dirs=package_dirs)
    raw = merge(load_preset(preset, skel.name), parse_overrides(list(overrides)))
    if "floor_band" not in raw and "gate_mm" not in raw:
        raw.update(crop_defaults(skel))
    custom = is_urdf_path(obj)
    raw.update(object=skel.name, urdf=str(Path(obj).resolve()) if custom else "", package_dirs=tuple(map(str, package_dirs)),
               method=method, preset=preset)
    return load(TrainConfig, raw, f"preset {preset}")


def from_dict(raw: dict[str, Any], where: str) -> TrainConfig:
    """A config saved with a run (config.json)."""
    return load(TrainConfig, raw, where)


def detection_defaults(obj: str, part: str) -> dict[str, Any]:
    """The ``part`` ("detector" or "verifier") settings of ``obj``'s section of ``train/detection.yaml``:
    what make detection and bench-fullframe train with ({} for a skeleton without a section)."""
    path = Path(__file__).resolve().parent / "detection.yaml"
    table = yaml.safe_load(path.read_text()) or {}
    section = table.get(obj) or {}
    if not isinstance(section, dict) or not isinstance(section.get(part, {}), dict):
        raise ConfigError(f"{path}: {obj}.{part}: expected a mapping of settings")
    return dict(section.get(part) or {})
