"""A study's recordings tracked side by side: one worker process per job, each tracking whole
recordings on one core (``TrackSettings.threads``), so a machine's cores all work on the study.

A lab's study is many sessions from one rig; tracking them one after another leaves all cores
but one mostly idle (a chunk's batches are small, and the network runs on one thread). Each
recording is tracked exactly as ``infer track`` tracks it alone (:func:`infer.track.track_files`):
same files, same figures, resumable the same way. A recording that fails is reported with its
error and the others go on.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from unittest.mock import patch

from infer.estimator import PoseEstimator
from infer.track import TrackSettings, session_name, track_files


@dataclass
class StudyResult:
    """Per recording its :func:`track_files` result (with the epoch seconds it ``started`` and
    ``ended`` in its worker) or its error's one line; the study's start (epoch s) and wall time."""

    results: dict[Path, dict] = field(default_factory=dict)
    errors: dict[Path, str] = field(default_factory=dict)
    start: float = 0.0
    wall_s: float = 0.0

    @property
    def frames(self) -> int:
        return sum(r["frames"] for r in self.results.values())

    @property
    def startup_s(self) -> float:
        """Seconds until the first worker began its first recording: processes spawned and their imports
        (the run is loaded and its networks exported within each worker's first recording)."""
        return min((r["started"] for r in self.results.values()), default=self.start) - self.start

    @property
    def warm_fps(self) -> float:
        """A long study's frames/s: per worker, frames over seconds of its recordings after its first
        (which loads the run and exports its networks), summed over workers; 0 when none had a second."""
        rate = 0.0
        for pid in {r["pid"] for r in self.results.values()}:
            mine = sorted((r for r in self.results.values() if r["pid"] == pid), key=lambda r: r["started"])[1:]
            if mine:
                rate += sum(r["frames"] for r in mine) / max(sum(r["ended"] - r["started"] for r in mine), 1e-9)
        return rate


def check_names(recordings: list[Path]) -> None:
    """One session file per recording in one folder: two recordings with the same session name
    (``a/depth`` and ``b/depth``) would overwrite each other's files, a clear error before any work."""
    seen: dict[str, Path] = {}
    for rec in recordings:
        name = session_name(rec)
        if name in seen:
            raise ValueError(f"{rec}: its session name {name!r} is also {seen[name]}'s; rename one or track them into different --out folders")
        seen[name] = rec


ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}  # per worker: a core each
_ESTIMATORS: dict[Path, PoseEstimator] = {}  # per worker process: each run loaded (and its networks exported) once


def _start_worker(parent: int) -> None:
    """A worker's libraries on one thread (OpenCV's pool would otherwise take every core in every
    worker), and its end when the study's process ends: killed, that process cannot shut its pool
    down, and its workers went on tracking (and writing the sessions a resumed study writes too),
    then waited for work for good."""
    import cv2

    cv2.setNumThreads(1)
    threading.Thread(target=_exit_with, args=(parent,), daemon=True).start()


def _exit_with(parent: int, every_s: float = 0.5) -> None:
    while os.getppid() == parent:
        time.sleep(every_s)
    os._exit(1)


def _track_one(recording: Path, run: Path, out: Path, kwargs: dict) -> dict:
    started = time.time()  # epoch seconds: comparable across the workers
    if run not in _ESTIMATORS:
        _ESTIMATORS[run] = PoseEstimator.load(run)
    res = track_files(recording, run, out, progress=False, est=_ESTIMATORS[run], **kwargs)
    return {**res, "started": started, "ended": time.time(), "pid": os.getpid()}


def track_study(recordings: list[Path], run: Path, out: Path, jobs: int = 2, settings: TrackSettings | None = None,
                progress: bool = True, **kwargs) -> StudyResult:
    """Track every recording into ``out`` with ``jobs`` worker processes (spawned: no forked torch
    state); ``kwargs`` go to :func:`track_files` (camera, intrinsics, size, smooth, resume, video_frames, nwb)."""
    from tqdm import tqdm

    check_names(recordings)
    res = StudyResult(start=time.time())
    # read by the workers' BLAS and OpenMP as they start (they are spawned as tasks are submitted)
    with patch.dict(os.environ, ONE_THREAD):
        with ProcessPoolExecutor(max_workers=max(1, min(jobs, len(recordings))), mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_start_worker, initargs=(os.getpid(),)) as pool:
            kw = {"settings": settings or TrackSettings(), **kwargs}
            futures = {pool.submit(_track_one, rec, run, out, kw): rec for rec in recordings}
            with tqdm(total=len(recordings), unit="recording", desc=f"track {len(recordings)} recordings", disable=not progress) as bar:
                for fut in as_completed(futures):
                    rec = futures[fut]
                    try:
                        res.results[rec] = fut.result()
                    except (ValueError, OSError, RuntimeError) as e:  # one bad recording does not stop the study
                        res.errors[rec] = str(e)
                    bar.update(1)
    res.wall_s = time.time() - res.start
    return res

