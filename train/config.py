"""Training configuration: frozen dataclasses, YAML presets, typed ``key=value`` overrides.

A preset file (``train/presets/<name>.yaml``) has a ``default`` section and one per object;
the resolved config is saved with every run, and a run rebuilds its networks from it alone.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

PRESET_DIR = Path(__file__).resolve().parent / "presets"
METHODS = ("baseline", "deepprior", "para", "para-dof", "seq")


@dataclass(frozen=True)
class Layer:
    """A conv layer: ``out`` channels, ``k`` x ``k`` kernel, ``stride``; then max-pool ``pool``
    (kernel) with ``pool_stride`` when pool > 0; ReLU after it (the paper's Tables 2-4 order)."""

    out: int
    k: int
    stride: int = 1
    pool: int = 0
    pool_stride: int = 2


@dataclass(frozen=True)
class NetSpec:
    """A CNN: conv ``layers``, then fully connected ``fc`` hidden sizes (ReLU), then a linear head.
    ``alexnet: true`` uses AlexNet's feature extractor instead of ``layers``."""

    layers: tuple[Layer, ...] = (Layer(16, 5, 2), Layer(32, 3, 2), Layer(64, 3, 2))
    fc: tuple[int, ...] = (256, 128)
    alexnet: bool = False


@dataclass(frozen=True)
class Augment:
    """In-plane rotation (degrees, uniform +-), scale (uniform +-fraction), shift (fraction of cube)."""

    rotate: float = 30.0
    scale: float = 0.1
    shift: float = 0.05


@dataclass(frozen=True)
class SeqConfig:
    """deep-L2S-seq: local patch of ``patch`` x cube around the parent's estimate, resized to
    ``input_px``; roll-in ``learned`` (stages < t as trained), ``reference`` (ground truth) or
    ``dagger`` (learned with probability ``beta`` per sample); ``noise`` (cube fraction) perturbs
    the initial state while training; ``ablation`` also trains the other roll-ins briefly;
    ``motion_scale`` scales a stage's raw output into its motion."""

    net: NetSpec = field(default_factory=lambda: NetSpec((Layer(16, 3, 2), Layer(32, 3, 2)), (128,)))
    input_px: int = 32
    patch: float = 0.5
    steps: int = 300
    rollin: str = "learned"
    beta: float = 0.5
    noise: float = 0.0
    ablation: bool = True
    ablation_steps: int = 100
    motion_scale: float = 0.1  # a stage's raw output x this is its motion (then tanh-bounded)


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run needs; ``object`` and ``method`` pick the data and the network."""

    object: str = "mouse"
    method: str = "para"
    preset: str = "fast"
    data: str = "data"
    runs: str = "runs"
    run_name: str = ""
    input_px: int = 64
    net: NetSpec = field(default_factory=NetSpec)
    gate_mm: float = 0.0  # object points: depth within nearest + gate (0: half the cube) ...
    floor_band: tuple[float, ...] = ()  # ... or, when set, (lo, hi) mm above the fitted floor plane
    pca_k: int = 30
    # para's raw outputs x this are its twists (zero: the home pose at initialisation). Under Adam it sets how
    # fast the head moves joints: mouse val 6.29 mm at 0.1, 5.74 at 1.0, 5.80 at 3.0 (6k steps; baseline 5.66).
    twist_scale: float = 1.0
    root_rotation_scale: float = 1.0  # the root's rotation may be a half turn
    batch: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-5
    steps: int = 2000
    eval_every: int = 250
    val_samples: int = 500
    augment: Augment = field(default_factory=Augment)
    seq: SeqConfig = field(default_factory=SeqConfig)
    seed: int = 0
    threads: int = 2

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class ConfigError(ValueError):
    """A bad preset, override or config file; the message names it and what was expected."""


def _coerce(default: Any, value: Any, where: str) -> Any:
    if dataclasses.is_dataclass(default):
        if isinstance(value, type(default)):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return build(type(default), {**_shallow(default), **value}, where)
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if where.endswith(".layers"):
            return tuple(v if isinstance(v, Layer) else build(Layer, v, f"{where}[]") for v in value)
        return tuple(type(default[0])(v) if default else v for v in value)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    try:
        return type(default)(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected {type(default).__name__}, got {value!r}") from None


def _shallow(obj: Any) -> dict[str, Any]:
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


def build(cls: type, raw: dict[str, Any], where: str) -> Any:
    """A frozen dataclass from a mapping; unknown keys and wrong types are errors."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown}; expected some of {sorted(known)}")
    required = [f.name for f in fields(cls) if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    missing = [k for k in required if k not in raw]
    if missing:
        raise ConfigError(f"{where}: missing keys {missing}")
    proto = cls(**{k: raw[k] for k in required}) if required else cls()
    return cls(**{k: _coerce(getattr(proto, k), v, f"{where}.{k}") for k, v in raw.items()})


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_preset(name: str, obj: str) -> dict[str, Any]:
    """The ``default`` section of a preset merged with the object's section."""
    path = PRESET_DIR / f"{name}.yaml"
    if not path.is_file():
        names = sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))
        raise ConfigError(f"{path}: no such preset; expected one of {names}")
    raw = yaml.safe_load(path.read_text()) or {}
    return _merge(raw.get("default", {}), raw.get(obj, {}))


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``a.b=1`` strings -> nested mapping, values parsed as YAML."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {item!r}: expected key=value, e.g. steps=500")
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = yaml.safe_load(value)
    return out


def resolve(obj: str, method: str, preset: str = "fast", overrides: list[str] = ()) -> TrainConfig:
    """Defaults <- preset (default, then object section) <- overrides."""
    if method not in METHODS:
        raise ConfigError(f"method {method!r}: expected one of {', '.join(METHODS)}")
    raw = _merge(load_preset(preset, obj), parse_overrides(list(overrides)))
    raw.update(object=obj, method=method, preset=preset)
    return build(TrainConfig, raw, f"preset {preset}")


def from_dict(raw: dict[str, Any], where: str) -> TrainConfig:
    """A config saved with a run (config.json)."""
    return build(TrainConfig, raw, where)
