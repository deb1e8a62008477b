"""Where a full frame's re-centring pass crops, chosen per pose run on full frames it was not trained on.

The second pass crops around the first estimate's keypoint centroid. Training's crops sit at the
centre of mass of the object's points around the true centroid (two refinement steps,
:func:`train.preprocess.refine_center`), and the same two steps around an estimate are what the
estimator did before. Beside a wall they are unstable: the wall's foot lies in the floor band and a
ball placed a few mm off takes in more or less of it, so a first estimate within 5 mm could end
50 mm off (the mouse's test_full frames 59 and 88). A :class:`Recentring` moves the crop only a share
``pull`` of the way from the estimate's centroid to the centre of mass after ``iters`` steps.

Measured (mean mm over frames found right, seq, detect_val / test_full / 400 more frames):
the mouse 9.19 / 12.88 / 7.75 with training's rule, 7.77 / 9.92 / 6.60 with 1 step and pull 0.5; the
fish 4.17 / 4.31 / 4.23, and 3.07 / 2.90 / 3.07 at the centroid itself (pull 0); the hand's best is
training's rule (24.74 / 28.35 / 26.50). So no one rule fits every object: :func:`calibrate` picks
the lowest mean on a validation split and saves it in the run folder (:data:`FILE`), which
:class:`infer.estimator.PoseEstimator` then uses; without the file, training's rule and one pass.

How many passes is chosen with the rule (:data:`MAX_PASSES`; one more only where it lowers the mean by
:data:`PASS_GAIN`). Each pass but the last is a seq run's para alone. Measured with the rules above (seq,
mean over found, 1 / 2 / 3 passes): the mouse's detect_val 8.63 / 8.40 / 8.25 mm, test_full 9.82 / 9.15 /
8.79, its sequences 4.72 / 4.45 / 4.26, the held-out mazes 11.21 / 10.25 / 10.01 (with their empty view
19.58 / 19.78 / 20.59); the fish's detect_val 3.33 / 3.29 / 3.38, test_full 3.76 / 3.68 / 3.75, its
sequences 2.32 / 1.96 / 1.54; the hand's detect_val 23.50 / 23.83 / 23.52, test_full 23.08 / 22.98 /
23.10. A detection 20-50 mm off is pulled only part of the way by one pass (the mouse's rule moves the
crop half-way), and the crop centre's mean distance to the keypoint centroid falls with each pass (the
mouse's test_full 22.2 -> 13.9 -> 12.9 mm).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from annotated_types import Le

from skeletons.config import STRICT, Fraction, NonNegativeInt, PositiveInt, load
from train.run import save_json

if TYPE_CHECKING:
    from infer.estimator import PoseEstimator

FILE = "recentre.json"
FORMAT = "deep-l2s-recentre/1"
MAX_PASSES = 3  # re-centring passes calibrate tries: each costs a network pass and a crop
PASS_GAIN = 0.01  # one more pass is chosen only where it lowers the mean by this share


@dataclass(frozen=True)
class Recentring:
    """Crop at centroid + ``pull`` x (centre of mass after ``iters`` refinement steps - centroid),
    ``passes`` times, each around the last pass's estimate."""

    __pydantic_config__ = STRICT
    iters: Annotated[NonNegativeInt, Le(4)] = 2
    pull: Fraction = 1.0
    passes: Annotated[PositiveInt, Le(MAX_PASSES)] = 1

    @property
    def refines(self) -> bool:
        """Whether the rule needs the centre of mass at all (else: the centroid itself)."""
        return self.pull > 0 and self.iters > 0

    @property
    def label(self) -> str:
        where = f"{self.iters} step{'s' * (self.iters > 1)}, pull {self.pull:g}" if self.refines else "centroid"
        return f"{where}, {self.passes} pass{'es' * (self.passes > 1)}"

    def centre(self, centroid: np.ndarray, refined: np.ndarray | None) -> np.ndarray:
        """The crop centre (3,) mm from the estimate's ``centroid`` and its refined centre (None: no
        object points around it, so the centroid)."""
        c = np.asarray(centroid, np.float64)
        return c if refined is None else c + self.pull * (np.asarray(refined, np.float64) - c)

    def around(self, centroid: np.ndarray, refine: Callable[[np.ndarray, int], np.ndarray | None]) -> np.ndarray:
        """:meth:`centre` with ``refine(centroid, iters)`` (the caller's centre of mass: the estimator's
        or the tracker's) called only when the rule needs it."""
        return self.centre(centroid, refine(centroid, self.iters) if self.refines else None)


TRAINING = Recentring()  # training's crops: two steps, all the way
CANDIDATES = (TRAINING, Recentring(1, 1.0), Recentring(2, 0.5), Recentring(1, 0.5), Recentring(1, 0.0))


def read(run: Path) -> Recentring:
    """The run's chosen rule (:data:`FILE`), or :data:`TRAINING` when it has none."""
    path = Path(run) / FILE
    if not path.is_file():
        return TRAINING
    raw = json.loads(path.read_text())
    if raw.get("format") != FORMAT:
        raise ValueError(f"{path}: format {raw.get('format')!r}, expected {FORMAT!r}")
    return load(Recentring, raw.get("chosen", {}), str(path))


def errors_by_rule(est: PoseEstimator, folder: Path, keypoints: list[int],
                   candidates: tuple[Recentring, ...] = CANDIDATES, passes: int = MAX_PASSES) -> np.ndarray:
    """Mean keypoint error (F, C, P) mm of each candidate rule after 1..``passes`` re-centring passes,
    over the frames of ``folder`` where the estimator's detection is right (within half a cube of the
    true centre); the first pass, and every pass but the last as para alone, as
    :meth:`~infer.estimator.PoseEstimator.estimate_batch` runs them."""
    from infer.estimator import check_depth
    from infer.fullframe_eval import frame_intrinsics
    from synth.shards import Split

    split, rows = Split(folder), []
    for i in range(len(split)):
        s = split[i]
        if not bool(s["present"]):
            continue
        k, d, truth = frame_intrinsics(split, s), check_depth(s["full"]), np.asarray(s["keypoints"], np.float64)
        det = est.detect(d, k)
        if not det.found or np.linalg.norm(det.center - np.asarray(s["center"], np.float64)) > 0.5 * est.cube_mm:
            continue
        first = est.predict_batch([est.crop_at(d, k, det.center, det.plane, iters=1)], first=True)[0]
        kps, errs = [first] * len(candidates), []
        for p in range(passes):
            crops = [est.recrop(d, k, kp, rule) for kp, rule in zip(kps, candidates, strict=True)]
            errs.append(np.linalg.norm(est.predict_batch(crops)[:, keypoints] - truth[keypoints], axis=-1).mean(-1))
            if p < passes - 1:
                kps = list(est.predict_batch(crops, first=True))
        rows.append(np.stack(errs, 1))
    return np.array(rows).reshape(-1, len(candidates), passes)


def fewest_passes(means: np.ndarray, gain: float = PASS_GAIN) -> int:
    """The passes (1-based) to use given the mean (P,) after each: one more only where it lowers the
    best mean so far by more than ``gain`` of it."""
    best = 0
    for p in range(1, len(means)):
        if means[p] < means[best] * (1 - gain):
            best = p
    return best + 1


def calibrate(est: PoseEstimator, folder: Path, keypoints: list[int],
              candidates: tuple[Recentring, ...] = CANDIDATES, passes: int = MAX_PASSES) -> dict[str, Any]:
    """Per candidate rule its passes (:func:`fewest_passes`), then the rule with the lowest mean error
    on ``folder`` at its passes (:func:`errors_by_rule`), written to the run folder (:data:`FILE`)
    with every rule's mean and median after each pass; returned as written."""
    err = errors_by_rule(est, folder, keypoints, candidates, passes)
    if len(err) == 0:
        raise ValueError(f"{folder}: no frame with the object was detected right; cannot choose a re-centring")
    means = err.mean(0)
    chosen = [replace(c, passes=fewest_passes(means[j])) for j, c in enumerate(candidates)]
    best = int(np.argmin([means[j, c.passes - 1] for j, c in enumerate(chosen)]))
    out = {"format": FORMAT, "chosen": asdict(chosen[best]), "split": str(folder), "frames": len(err),
           "candidates": [{**asdict(replace(c, passes=p + 1)), "mean_mm": float(means[j, p]), "median_mm": float(np.median(err[:, j, p]))}
                          for j, c in enumerate(candidates) for p in range(passes)]}
    save_json(Path(est.run) / FILE, out)
    return out
