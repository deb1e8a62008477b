"""Propose and verify: single-frame detection that a wall top, a tank rim or an empty arena cannot fool.

Proposals are the centre detector's strongest heatmap peaks (:mod:`infer.centre_detector`) and the
geometric detector's blob (:mod:`infer.detect`); the estimator refines each as it refines its crops
and drops near-duplicates; the verifier (:mod:`train.verifier`) scores the cube at each, and the
likeliest is the object when it clears the run's threshold. Otherwise "not found", with the
likeliest score in the reason. The score is the estimate's presence probability.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np
import torch
from torch import nn

from infer.centre_detector import CentreDetector
from infer.detect import Detection, Plane, Target
from infer.runtime import Compiled, onnx_cache
from synth.camera import Intrinsics
from train.verifier import VerifierConfig, load_verifier, verifier_input, view_probabilities


@dataclass(frozen=True)
class Proposal:
    """A candidate centre (3,) mm, where it came from ("heatmap", "geometric", or both joined by
    "+"), that source's score, and the floor plane the geometric detector fitted (or None)."""

    center: np.ndarray
    source: str
    score: float
    plane: Plane | None = None

    @property
    def agreed(self) -> bool:
        """Both detectors proposed it."""
        return "+" in self.source


def proposals(depth_mm: np.ndarray, k: Intrinsics, centre: CentreDetector | None, geometric: Detection | None,
              background: np.ndarray | None = None, top: int = 5) -> list[Proposal]:
    """The heatmap's ``top`` peaks (masked by the ``background`` when given), then the geometric
    detection when it found something."""
    out = [] if centre is None else [Proposal(c, "heatmap", s) for s, c in centre.peaks(depth_mm, k, background, top)]
    if geometric is not None and geometric.found:
        out.append(Proposal(np.asarray(geometric.center, np.float64), "geometric", geometric.score, geometric.plane))
    return out


def distinct(centres: list[tuple[np.ndarray, Proposal]], radius_mm: float) -> list[tuple[np.ndarray, Proposal]]:
    """Refined centres with the later of any two within ``radius_mm`` merged into the earlier: its
    centre kept, the sources joined when they differ (both detectors agree), the plane kept if any."""
    kept: list[tuple[np.ndarray, Proposal]] = []
    for c, p in centres:
        near = next((j for j, (q, _) in enumerate(kept) if np.linalg.norm(c - q) <= radius_mm), None)
        if near is None:
            kept.append((c, p))
            continue
        q, first = kept[near]
        if p.source not in first.source.split("+"):
            kept[near] = (q, replace(first, source=f"{first.source}+{p.source}", plane=first.plane or p.plane))
    return kept


@dataclass
class Verifier:
    """A trained verifier run (:mod:`train.verifier`)."""

    cfg: VerifierConfig
    model: nn.Module  # a CropNet, or the Members of a run with several
    run: Path | None = None
    backend: str = "onnxruntime"  # what runs the network (:mod:`infer.runtime`)

    @cached_property
    def net(self) -> Compiled:
        """The network as :mod:`infer.runtime` runs it, built at first use."""
        return Compiled(self.model, self.backend, f"verifier {self.run}", onnx_cache(self.run))

    @classmethod
    def load(cls, run: str | Path, target: Target, backend: str = "onnxruntime") -> Verifier:
        cfg, model = load_verifier(run)
        if abs(cfg.cube_mm - target.cube_mm) > 1e-6:
            raise ValueError(f"verifier {run}: trained for a {cfg.cube_mm:g} mm cube, the pose run uses {target.cube_mm:g} mm")
        return cls(cfg, model, Path(run), backend)

    def probabilities(self, depth_mm: np.ndarray, k: Intrinsics, centres: list[np.ndarray]) -> np.ndarray:
        """The probability (N,) that the cube at each centre (3,) mm of one frame holds the object."""
        return self.probabilities_in([depth_mm] * len(centres), k, centres)

    @torch.no_grad()
    def probabilities_in(self, frames: Sequence[np.ndarray], k: Intrinsics, centres: Sequence[np.ndarray]) -> np.ndarray:
        """The probability (N,) that the cube at centre i (3,) mm of frame i holds the object."""
        if not len(centres):
            return np.zeros(0)
        x = torch.from_numpy(np.stack([verifier_input(d, k, c, self.cfg) for d, c in zip(frames, centres, strict=True)]))
        return view_probabilities(self.net, x, self.cfg.views)

    def threshold_for(self, prop: Proposal) -> float:
        """The probability a candidate must reach to be the object: lower where both detectors proposed it."""
        return self.cfg.threshold_agreed if prop.agreed else self.cfg.threshold

    def choose(self, depth_mm: np.ndarray, k: Intrinsics, refined: list[tuple[np.ndarray, Proposal]],
               probs: np.ndarray | None = None) -> Detection:
        """The likeliest refined proposal as the detection, or not found with the reason; ``probs``:
        their probabilities (:meth:`probabilities`) when already known."""
        if not refined:
            return Detection(None, "no candidate: neither the heatmap nor the geometric detector proposed one")
        p = self.probabilities(depth_mm, k, [c for c, _ in refined]) if probs is None else probs
        best = int(np.argmax(p))
        c, prop = refined[best]
        thr = self.threshold_for(prop)
        if p[best] < thr:
            return Detection(None, f"{len(refined)} candidates, the likeliest ({prop.source}) {p[best]:.2f} below the "
                                   f"verifier's threshold {thr:.2f}: no object", score=float(p[best]))
        return Detection(c, plane=prop.plane, score=float(p[best]), vouched=True)
