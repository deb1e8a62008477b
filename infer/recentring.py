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
on a validation split and saves its choice in the run folder (:data:`FILE`), which
:class:`infer.estimator.PoseEstimator` then uses; without the file, training's rule and one pass.

How many passes is chosen with the rule (:data:`MAX_PASSES`; more only where they are worth them,
:func:`run_rule`). Each pass but the last is a seq run's para alone. Measured with the rules above (seq,
mean over found, 1 / 2 / 3 passes): the mouse's detect_val 8.63 / 8.40 / 8.25 mm, test_full 9.82 / 9.15 /
8.79, its sequences 4.72 / 4.45 / 4.26, the held-out mazes 11.21 / 10.25 / 10.01 (with their empty view
19.58 / 19.78 / 20.59); the fish's detect_val 3.33 / 3.29 / 3.38, test_full 3.76 / 3.68 / 3.75, its
sequences 2.32 / 1.96 / 1.54; the hand's detect_val 23.50 / 23.83 / 23.52, test_full 23.08 / 22.98 /
23.10. A detection 20-50 mm off is pulled only part of the way by one pass (the mouse's rule moves the
crop half-way), and the crop centre's mean distance to the keypoint centroid falls with each pass (the
mouse's test_full 22.2 -> 13.9 -> 12.9 mm).

A rule chosen so fits the starts it was chosen on, the verifier's detections, and can fail from rougher ones:
the mouse's pick of 1 step at pull 0.5 and 2 passes, 0.03 mm better on detect_val than its runner-up, took its
sequences' geometric detections with their median as background from 2.74 to 9.38 mm over found frames (starts
50 mm off, which one pass at half the pull does not bring back). So :func:`calibrate` weighs every rule also from
the same starts a third of a cube off (:data:`OFFSET`) and with passes that settle (:attr:`Recentring.settle`: a
pass whose crop moved less than that share of the cube is the last, so a good start costs one pass and a bad
one more), and keeps two: the run's rule for the starts it was chosen on (every pass run, more only where they are
worth them: :func:`run_rule`), and a rough one for starts no verifier vouched for
(:meth:`infer.estimator.PoseEstimator.rule_for`): the fewest passes within :data:`PASS_GAIN` of the lowest mean
over three sets of starts together (:data:`STARTS`, :func:`choose`): the detections', those a third of a cube off,
and the geometric detector's own. Without the third, the fish's rough rule (2 steps at half the pull, up to 3 passes)
took its sequences' geometric detections without a background to 2.14 mm over found frames, where its own rule (the
centroid) gave 1.64; with it, the centroid up to 3 passes settled under 0.02 cube: 1.43 (with their median as
background 2.96 -> 2.55, test_full's geometric rows 3.60-3.79 -> 3.32-3.43). Chosen on the far starts alone, the
mouse's (1 step, pull 1, up to 3 passes settled under 0.02) took its sequences' geometric detections with their median
from 9.38 to 2.48 mm but its held-out mazes' with the empty view from 18.61 to 21.06: a geometric detection
with a background may be near. Settling passes for the run's rule too were tried: detect_val
chose the mouse's 2 steps at half the pull, up to 3 passes settled under 0.04 cube (7.32 against 7.41 mm), and
test_full went 6.63 -> 6.73 mm over found, the held-out mazes 9.98 -> 11.48, its sequences tracked 3.00 -> 4.44.

The best rules differ by less than detect_val can tell: a pass's gain there has a paired standard error of 0.15-0.20 mm
(the mouse) and 0.06-0.12 mm (the fish), as large as the gains the choice turns on, and test_full disagrees with it
both ways (RESULTS.md, after the full-frame section: the mouse's 3 passes no better than 2, -0.18 +- 0.37 mm; the fish's
1-pass runner-up +0.31 +- 0.13 mm worse). So :func:`calibrate` takes several splits (the bench and ``make detection``:
detect_val and recentre_val, three times its frames), and the run's rule is :func:`run_rule`'s: more passes, of any
candidate, only where they are :func:`worth` them against the fewest passes' best (:data:`PASS_GAIN` and one standard
error, :data:`PASS_Z`; before, a pass per candidate by the gain alone, then the lowest mean of any passes). On the two
splits together (the mouse 2613 frames found right, the fish 1794) it picks the mouse's 1 step, pull 0.5, 2 passes for
seq and para (the old choice: 2 steps, 3 passes for seq, 7.791 against 7.845 mm) and the fish's centroid, 2 passes, for
both (the same at a standard error of 0 or 1; at 2, one pass for seq); detect_val alone picked 2 steps, pull 0.5, 1 pass
for the fish, which test_full finds worse.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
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
PASS_GAIN = 0.01  # more passes are chosen only where they lower the mean by this share
PASS_Z = 1.0  # ... and by more than this many standard errors of the per-frame difference (the run's rule: run_rule)
SETTLES = (0.02, 0.04)  # shares of the cube: a pass whose crop moved less is the last (Recentring.settle)
OFFSET = 1 / 3  # cubes: calibrate's second set of starts, each detection moved this far across the view


@dataclass(frozen=True)
class Recentring:
    """Crop at centroid + ``pull`` x (centre of mass after ``iters`` refinement steps - centroid),
    ``passes`` times, each around the last pass's estimate."""

    __pydantic_config__ = STRICT
    iters: Annotated[NonNegativeInt, Le(4)] = 2
    pull: Fraction = 1.0
    passes: Annotated[PositiveInt, Le(MAX_PASSES)] = 1
    settle: Fraction = 0.0  # a pass whose crop moved less than this share of the cube is the last (0: always ``passes``)

    @property
    def refines(self) -> bool:
        """Whether the rule needs the centre of mass at all (else: the centroid itself)."""
        return self.pull > 0 and self.iters > 0

    @property
    def label(self) -> str:
        where = f"{self.iters} step{'s' * (self.iters > 1)}, pull {self.pull:g}" if self.refines else "centroid"
        most = f"up to {self.passes} passes, settled under {self.settle:g} cube" if self.settle > 0 and self.passes > 1 else ""
        return f"{where}, {most or f'{self.passes} pass' + 'es' * (self.passes > 1)}"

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


def read_rules(run: Path) -> tuple[Recentring, Recentring, bool]:
    """The run's rules from its file (:data:`FILE`), read once: (its own, the one for starts no verifier
    vouched for, whether its own was chosen on vouched starts). Without the file :data:`TRAINING` for
    both; a file from before the rough rule: its one rule for both, not chosen on vouched starts."""
    path = Path(run) / FILE
    if not path.is_file():
        return TRAINING, TRAINING, False
    raw = json.loads(path.read_text())
    if raw.get("format") != FORMAT:
        raise ValueError(f"{path}: format {raw.get('format')!r}, expected {FORMAT!r}")
    own = load(Recentring, raw.get("chosen", {}), str(path))
    rough = load(Recentring, raw["rough"], str(path)) if "rough" in raw else own
    return own, rough, raw.get("starts") == "vouched"


def read(run: Path, rough: bool = False) -> Recentring:
    """The run's chosen rule (:func:`read_rules`); ``rough``: the one for starts no verifier vouched for."""
    return read_rules(run)[1 if rough else 0]


def start_offset(i: int, cube_mm: float, offset_cubes: float) -> np.ndarray:
    """The displacement (3,) mm of frame ``i``'s start: ``offset_cubes`` of a cube across the view, in
    a direction of its own (seeded by the frame), as a detection that took the mouse's edge or the
    shadow beside it would be off."""
    if offset_cubes == 0:
        return np.zeros(3)
    a = np.random.default_rng(i).uniform(0, 2 * np.pi)
    return offset_cubes * cube_mm * np.array([np.cos(a), np.sin(a), 0.0])


def chains(est: PoseEstimator, folder: Path, keypoints: list[int], candidates: tuple[Recentring, ...] = CANDIDATES,
           passes: int = MAX_PASSES, offset_cubes: float = 0.0, geometric: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Per frame of ``folder`` where the estimator's detection is right (within half a cube of the true
    centre) and per candidate rule, after each of 1..``passes`` re-centring passes: the mean keypoint error
    (F, C, P) mm and how far that pass's crop moved from the one before (F, C, P) in cubes; the first
    pass, and every pass but the last as para alone, as :meth:`~infer.estimator.PoseEstimator.estimate_batch`
    runs them; ``offset_cubes``: each start moved that far off the detection (:func:`start_offset`); ``geometric``:
    the geometric detector's detections (no background) instead of the estimator's own."""
    from infer.estimator import check_depth
    from infer.fullframe_eval import frame_intrinsics
    from synth.shards import Split

    split, rows, moves = Split(folder), [], []
    for i in range(len(split)):
        s = split[i]
        if not bool(s["present"]):
            continue
        k, d, truth = frame_intrinsics(split, s), check_depth(s["full"]), np.asarray(s["keypoints"], np.float64)
        det = est.geometric(d, k) if geometric else est.detect(d, k)
        if not det.found or np.linalg.norm(det.center - np.asarray(s["center"], np.float64)) > 0.5 * est.cube_mm:
            continue
        crop = est.crop_at(d, k, det.center + start_offset(i, est.cube_mm, offset_cubes), det.plane, iters=1)
        first = est.predict_batch([crop], first=True)[0]
        kps, before, errs, moved = [first] * len(candidates), [crop[1]] * len(candidates), [], []
        for p in range(passes):
            crops = [est.recrop(d, k, kp, rule) for kp, rule in zip(kps, candidates, strict=True)]
            errs.append(np.linalg.norm(est.predict_batch(crops)[:, keypoints] - truth[keypoints], axis=-1).mean(-1))
            moved.append([np.linalg.norm(c[1] - b) / est.cube_mm for c, b in zip(crops, before, strict=True)])
            before = [c[1] for c in crops]
            if p < passes - 1:
                kps = list(est.predict_batch(crops, first=True))
        rows.append(np.stack(errs, 1))
        moves.append(np.array(moved).T)
    shape = (-1, len(candidates), passes)
    return np.array(rows).reshape(shape), np.array(moves).reshape(shape)


def settled(errors: np.ndarray, moves: np.ndarray, passes: int, settle: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame the error and the passes used (1-based) of one rule from its :func:`chains` (F, P): the
    first pass whose crop moved less than ``settle`` cubes is the last, else pass ``passes``."""
    still = moves[:, :passes] < settle
    still[:, passes - 1] = True
    used = np.argmax(still, axis=1)
    return errors[np.arange(len(errors)), used], used + 1


def choose(means: np.ndarray, used: np.ndarray, gain: float = PASS_GAIN) -> int:
    """The option to take, given each one's mean error (N,) and mean passes used (N,): the fewest passes
    among those within ``gain`` of the lowest mean (of them, the lowest mean)."""
    near = np.flatnonzero(means <= means.min() * (1 + gain))
    return int(min(near, key=lambda n: (used[n], means[n])))


def worth(better: np.ndarray, than: np.ndarray, gain: float = PASS_GAIN, z: float = PASS_Z) -> bool:
    """Whether per-frame errors ``better`` (F,) of an option with more passes are worth them against ``than``'s
    (F,), the same frames: the mean lower by more than ``gain`` of ``than``'s and by more than ``z`` standard
    errors of the paired difference (one frame: never)."""
    d = np.asarray(than, np.float64) - np.asarray(better, np.float64)
    if len(d) < 2:
        return False
    return bool(d.mean() > gain * np.mean(than) and d.mean() > z * d.std(ddof=1) / np.sqrt(len(d)))


def run_rule(errors: np.ndarray, gain: float = PASS_GAIN, z: float = PASS_Z) -> tuple[int, int]:
    """(candidate, passes) of the run's rule from :func:`chains`' errors (F, C, P): the lowest mean of the fewest
    passes, replaced by an option of more passes (any candidate) only where it is :func:`worth` them against it."""
    opts = sorted(((j, p) for j in range(errors.shape[1]) for p in range(errors.shape[2])),
                  key=lambda o: (o[1], errors[:, o[0], o[1]].mean()))
    best = opts[0]
    for j, p in opts[1:]:
        if p > best[1] and worth(errors[:, j, p], errors[:, best[0], best[1]], gain, z):
            best = (j, p)
    return best[0], best[1] + 1


def options(candidates: tuple[Recentring, ...] = CANDIDATES, passes: int = MAX_PASSES) -> list[Recentring]:
    """Every rule calibrate weighs: each candidate at 1..``passes`` passes, each of several passes
    every pass or settling (:data:`SETTLES`)."""
    return [replace(c, passes=p, settle=t) for c in candidates for p in range(1, passes + 1)
            for t in ((0.0, *SETTLES) if p > 1 else (0.0,))]


STARTS = {"": {}, "_offset": {"offset_cubes": OFFSET}, "_geometric": {"geometric": True}}  # calibrate's sets of starts


def option_figures(err: np.ndarray, moves: np.ndarray, rules: list[Recentring],
                   candidates: tuple[Recentring, ...] = CANDIDATES) -> list[dict[str, float]]:
    """Per option of ``rules`` its mean and median error (mm) and mean passes used over one set of starts'
    :func:`chains` (F, C, P), the frames' passes settled by the option (:func:`settled`)."""
    out = []
    for rule in rules:
        j = next(n for n, c in enumerate(candidates) if (c.iters, c.pull) == (rule.iters, rule.pull))
        e, used = settled(err[:, j], moves[:, j], rule.passes, rule.settle)
        out.append({"mean_mm": float(e.mean()), "median_mm": float(np.median(e)), "passes_used": float(used.mean())})
    return out


def chains_over(est: PoseEstimator, folders: Sequence[Path], keypoints: list[int], candidates: tuple[Recentring, ...],
                passes: int, **how: Any) -> tuple[np.ndarray, np.ndarray]:
    """:func:`chains` of every folder, their frames one after another."""
    got = [chains(est, f, keypoints, candidates, passes, **how) for f in folders]
    return np.concatenate([g[0] for g in got]), np.concatenate([g[1] for g in got])


def calibrate(est: PoseEstimator, folders: Path | Sequence[Path], keypoints: list[int],
              candidates: tuple[Recentring, ...] = CANDIDATES, passes: int = MAX_PASSES) -> dict[str, Any]:
    """On the frames of ``folders`` (:func:`chains`): the rule for the estimator's own detections, from their starts,
    every pass run, by :func:`run_rule` (more passes only where they are worth them); and the rule for
    starts no verifier vouched for (a geometric detection, a blob of what moved: near or far), of every option
    (:func:`options`, settling too) by :func:`choose` on the mean over three sets of starts (:data:`STARTS`):
    the detections', the same :data:`OFFSET` cubes off, and the geometric detector's own (where it found any
    right); written to the run folder (:data:`FILE`) with every option's figures; returned as written."""
    folders = [Path(folders)] if isinstance(folders, (str, Path)) else [Path(f) for f in folders]
    sets = {"": chains_over(est, folders, keypoints, candidates, passes)}
    if len(sets[""][0]) == 0:
        raise ValueError(f"{', '.join(map(str, folders))}: no frame with the object was detected right; cannot choose a re-centring")
    sets |= {key: chains_over(est, folders, keypoints, candidates, passes, **how) for key, how in STARTS.items() if key}
    rules = options(candidates, passes)
    figures = {key: option_figures(e, m, rules, candidates) for key, (e, m) in sets.items() if len(e)}  # geometric: maybe none right
    rows = [(rule, {f"{name}{key}": f[n][name] for key, f in figures.items() for name in f[n]}) for n, rule in enumerate(rules)]
    j, p = run_rule(sets[""][0])
    best = rules.index(replace(candidates[j], passes=p, settle=0.0))
    rough = choose(*(np.mean([[f[n][name] for n in range(len(rules))] for f in figures.values()], axis=0)
                     for name in ("mean_mm", "passes_used")))
    out = {"format": FORMAT, "chosen": asdict(rules[best]), "rough": asdict(rules[rough]),
           "starts": "any" if est.verifier is None else "vouched", "split": [str(f) for f in folders], "frames": len(sets[""][0]),
           "frames_geometric": len(sets["_geometric"][0]), "offset_cubes": OFFSET,
           "candidates": [{**asdict(rule), **r} for rule, r in rows]}
    save_json(Path(est.run) / FILE, out)
    return out
