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
:class:`infer.estimator.PoseEstimator` then uses; without the file, training's rule. A second
re-centring pass by the chosen rule lowered detect_val's means (mouse 7.77 -> 6.78, fish 3.07 -> 2.90,
hand 24.74 -> 24.30) but raised test_full's (mouse 10.50 -> 11.12, fish 3.79 -> 3.98) at 0.7-0.97x
the frame rate, so one pass stays (:data:`infer.estimator.RECENTRE`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from annotated_types import Le

from skeletons.config import STRICT, Fraction, NonNegativeInt, load
from train.run import save_json

if TYPE_CHECKING:
    from infer.estimator import PoseEstimator

FILE = "recentre.json"
FORMAT = "deep-l2s-recentre/1"


@dataclass(frozen=True)
class Recentring:
    """Crop at centroid + ``pull`` x (centre of mass after ``iters`` refinement steps - centroid)."""

    __pydantic_config__ = STRICT
    iters: Annotated[NonNegativeInt, Le(4)] = 2
    pull: Fraction = 1.0

    @property
    def refines(self) -> bool:
        """Whether the rule needs the centre of mass at all (else: the centroid itself)."""
        return self.pull > 0 and self.iters > 0

    @property
    def label(self) -> str:
        return f"{self.iters} step{'s' * (self.iters > 1)}, pull {self.pull:g}" if self.refines else "centroid"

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
                   candidates: tuple[Recentring, ...] = CANDIDATES) -> np.ndarray:
    """Mean keypoint error (F, C) mm of each candidate rule over the frames of ``folder`` where the
    estimator's detection is right (within half a cube of the true centre); the first pass, as
    :meth:`~infer.estimator.PoseEstimator.estimate_batch` runs it, is shared."""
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
        first = est.predict_batch([est.crop_at(d, k, det.center, det.plane, iters=1)], first=est.recentre > 0)[0]
        kps = est.predict_batch([est.recrop(d, k, first, rule) for rule in candidates])
        rows.append(np.linalg.norm(kps[:, keypoints] - truth[keypoints], axis=-1).mean(-1))
    return np.array(rows).reshape(-1, len(candidates))


def calibrate(est: PoseEstimator, folder: Path, keypoints: list[int],
              candidates: tuple[Recentring, ...] = CANDIDATES) -> dict[str, Any]:
    """The candidate with the lowest mean error on ``folder`` (:func:`errors_by_rule`), written to the
    run folder (:data:`FILE`) with every candidate's mean and median; returned as written."""
    err = errors_by_rule(est, folder, keypoints, candidates)
    if len(err) == 0:
        raise ValueError(f"{folder}: no frame with the object was detected right; cannot choose a re-centring")
    best = int(np.argmin(err.mean(0)))
    out = {"format": FORMAT, "chosen": asdict(candidates[best]), "split": str(folder), "frames": len(err),
           "candidates": [{**asdict(c), "mean_mm": float(err[:, j].mean()), "median_mm": float(np.median(err[:, j]))}
                          for j, c in enumerate(candidates)]}
    save_json(Path(est.run) / FILE, out)
    return out
