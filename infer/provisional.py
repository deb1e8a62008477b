"""A second look at frames the verifier refused: its likeliest candidate, at or above a second, lower threshold,
stands when the pose estimate there explains the cube's points (:func:`infer.confidence.confidence`, the product of
coverage, support and agreement, at least ``min_fit``). The verifier's own threshold is chosen on detect_val's
proposals one candidate at a time (:func:`train.verifier.choose_thresholds`); this pair is chosen per pose run on
whole-pipeline estimates (:func:`choose`: least cost on detect_val and recentre_val), since the fit is its network's.

The verifier's threshold lowered alone reports empty frames that the fit tells apart: the mouse's test_full frame 72,
empty, is reported at 0.891 under a threshold of 0.7 or 0.8 alone, its fit 0.000 (right estimates: median 0.52).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

FILE = "provisional.json"  # in the pose run's folder, beside recentre.json
FORMAT = "deep-l2s-provisional/1"
THRESHOLDS = (0.5, 0.6, 0.7, 0.8, 0.9)  # the second threshold's candidates
MIN_FITS = (0.0, 0.01, 0.02, 0.05, 0.1)  # the least fit's
WRONG_COST = 5  # a wrong object or a reported empty frame costs this many misses (as the verifier's thresholds do)


@dataclass(frozen=True)
class Provisional:
    """The second threshold on the verifier's probability, and the least fit an estimate there needs."""

    threshold: float
    min_fit: float


def read(run: Path) -> Provisional | None:
    """The run's chosen pair, or None (no file, or the choice was to take none)."""
    path = Path(run) / FILE
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    if doc.get("format") != FORMAT:
        raise ValueError(f"{path}: format {doc.get('format')!r}, expected {FORMAT!r}")
    chosen = doc.get("chosen")
    return None if chosen is None else Provisional(float(chosen["threshold"]), float(chosen["min_fit"]))


def cost(records: dict[str, np.ndarray], pair: Provisional | None) -> dict[str, int]:
    """Frames found right, empty frames reported, wrong objects, and the cost (misses + WRONG_COST x (reported +
    wrong)) of :func:`records_of`'s ``records`` when the refused frames ``pair`` admits are taken (None: none)."""
    present, right = records["present"], records["right"]
    taken = records["found"].copy()
    if pair is not None:
        taken |= records["refused"] & (records["p"] >= pair.threshold) & (records["fit"] >= pair.min_fit)
    hit = taken & present & right
    reported, wrong = int((taken & ~present).sum()), int((taken & present & ~right).sum())
    return {"right": int(hit.sum()), "reported": reported, "wrong": wrong,
            "cost": int((present & ~hit).sum()) + WRONG_COST * (reported + wrong)}


def choose(records: dict[str, np.ndarray]) -> tuple[Provisional | None, list[dict[str, Any]]]:
    """The least-cost pair of :data:`THRESHOLDS` x :data:`MIN_FITS`, or None when taking no refused frame costs no
    more; ties go to the stricter pair (the higher threshold, then the higher fit). Also every pair's figures."""
    table = [{"threshold": None, "min_fit": None, **cost(records, None)}]
    table += [{"threshold": t, "min_fit": c, **cost(records, Provisional(t, c))} for t in THRESHOLDS for c in MIN_FITS]
    best = min(table, key=lambda r: (r["cost"], r["threshold"] is not None, -(r["threshold"] or 0), -(r["min_fit"] or 0)))
    return (None if best["threshold"] is None else Provisional(best["threshold"], best["min_fit"])), table


def records_of(est, folders: list[Path]) -> dict[str, np.ndarray]:
    """Per frame of the splits at ``folders`` through ``est``'s whole pipeline (no background): whether the object is
    there; found by the verifier; refused but with a candidate; that candidate's probability and its estimate's fit
    (0 where the verifier vouched); whether the estimate is the object's (keypoint centroid within half a cube)."""
    from infer.estimator import check_depth
    from infer.fullframe_eval import frame_intrinsics
    from synth.shards import Split

    keep, est.provisional = est.provisional, Provisional(0.0, 0.0)  # every refused candidate kept, to be measured
    rows = []
    try:
        for folder in folders:
            split = Split(Path(folder))
            for i in range(len(split)):
                s = split[i]
                d, k = check_depth(s["full"]), frame_intrinsics(split, s)
                present = bool(s["present"]) if "present" in s else True
                e = est.estimate(d, k)
                right = e.found and present and float(np.linalg.norm(e.keypoints.mean(0) - s["keypoints"].mean(0))) < est.cube_mm / 2
                second = e.fit is not None
                rows.append((present, e.found and not second, second, e.confidence, e.fit or 0.0, right))
    finally:
        est.provisional = keep
    a = np.array(rows, dtype=np.float64).reshape(-1, 6)
    return {name: a[:, j] if name in ("p", "fit") else a[:, j] > 0
            for j, name in enumerate(("present", "found", "refused", "p", "fit", "right"))}


def write(run: Path, pair: Provisional | None, table: list[dict[str, Any]], folders: list[Path], frames: int) -> Path:
    """The choice and every pair's figures as the run's :data:`FILE`."""
    path = Path(run) / FILE
    doc = {"format": FORMAT, "chosen": None if pair is None else asdict(pair), "split": [str(f) for f in folders],
           "frames": frames, "wrong_cost": WRONG_COST, "table": table}
    path.write_text(json.dumps(doc, indent=1))
    return path
