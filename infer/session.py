"""Session files: chunks written atomically while tracking, then one HDF5 and one CSV per session.

While a run goes on, ``<out>/<name>.partial/`` holds ``meta.json`` and one ``chunk_<start>.npz``
per chunk, each written under a temporary name and renamed when complete, so a killed run resumes
after its last whole chunk. At the end the chunks become ``<name>.h5`` and ``<name>.csv``, each
written as ``.tmp`` and renamed: a session file that exists is complete.

HDF5 layout (N frames, T keypoints): ``frame`` (N,) int64, ``timestamp`` (N,) s, ``found`` (N,) bool,
``confidence`` (N,) float32, ``center`` (N, 3) mm, ``keypoints_raw`` (N, T, 3) mm (NaN where not
found), ``keypoints`` (N, T, 3) mm (smoothed offline, or raw with ``smooth=False``),
``keypoints_one_euro`` (N, T, 3) (the causal filter, when smoothing), ``twists`` (N, T, 6) when the
model gives them; attrs: intrinsics, run, recording, keypoint_names, parents, cube_mm, settings.
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from infer.smoothing import ONE_EURO, SAVGOL, one_euro, savgol

PER_FRAME = ("frame", "timestamp", "found", "confidence", "center", "keypoints_raw")


@dataclass
class SessionMeta:
    """What the session is of: checked on resume, written as HDF5 attributes."""

    recording: str
    frames: int
    run: str
    keypoint_names: list[str]
    parents: list[int]
    intrinsics: list[float]  # fx, fy, cx, cy, width, height
    cube_mm: float
    chunk: int
    settings: dict[str, Any] = field(default_factory=dict)


def _atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)  # atomic against a killed process; no fsync (a chunk unreadable after a crash is redone)


class SessionWriter:
    """Chunk store of one session under ``out`` with base name ``name``."""

    def __init__(self, out: Path, name: str, meta: SessionMeta, resume: bool):
        self.out, self.name, self.meta = out, name, meta
        self.partial = out / f"{name}.partial"
        self.h5, self.csv = out / f"{name}.h5", out / f"{name}.csv"
        out.mkdir(parents=True, exist_ok=True)
        meta_file = self.partial / "meta.json"
        if resume and meta_file.is_file():
            old = json.loads(meta_file.read_text())
            if old != json.loads(json.dumps(meta.__dict__)):
                diff = sorted(k for k in old if old[k] != json.loads(json.dumps(meta.__dict__)).get(k))
                raise ValueError(f"{self.partial}: was started with other {', '.join(diff)}; run without --resume to start again")
        else:
            shutil.rmtree(self.partial, ignore_errors=True)
            self.partial.mkdir(parents=True)
            meta_file.write_text(json.dumps(meta.__dict__))

    def _chunk_path(self, start: int) -> Path:
        return self.partial / f"chunk_{start:09d}.npz"

    def done(self) -> list[int]:
        """Start frames of the complete chunks, in order; a last chunk that does not load (a power
        cut after its rename) is removed, to be tracked again."""
        starts = sorted(int(p.stem.split("_")[1]) for p in self.partial.glob("chunk_*.npz"))
        if starts:
            try:
                self.load_chunk(starts[-1])
            except (OSError, ValueError, EOFError, zipfile.BadZipFile):
                self._chunk_path(starts.pop()).unlink()
        return starts

    def next_frame(self) -> int:
        """The first frame no complete chunk covers (chunks are consecutive from 0)."""
        starts = self.done()
        expected = list(range(0, len(starts) * self.meta.chunk, self.meta.chunk))
        if starts != expected:
            raise ValueError(f"{self.partial}: chunks {starts[:5]}... are not consecutive from 0; run without --resume")
        return min(len(starts) * self.meta.chunk, self.meta.frames)

    def write_chunk(self, start: int, arrays: dict[str, np.ndarray]) -> None:
        """One chunk's per-frame arrays (and ``state_*`` arrays to resume from), atomically."""
        _atomic_savez(self._chunk_path(start), arrays)

    def load_chunk(self, start: int) -> dict[str, np.ndarray]:
        with np.load(self._chunk_path(start), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def finish(self, smooth: bool = True) -> tuple[Path, Path]:
        """Chunks -> HDF5 and CSV (each under .tmp, then renamed); the chunk folder is removed."""
        data = self._gather()
        data["keypoints"] = data["keypoints_raw"]
        if smooth:
            data["keypoints"] = savgol(data["keypoints_raw"], **SAVGOL).astype(np.float32)
            data["keypoints_one_euro"] = one_euro(data["keypoints_raw"], data["timestamp"], **ONE_EURO).astype(np.float32)
        write_hdf5(self.h5, data, self.meta, {"smoothing": {"keypoints": "savgol", **SAVGOL, "one_euro": ONE_EURO} if smooth else "none"})
        write_csv(self.csv, data, self.meta.keypoint_names)
        shutil.rmtree(self.partial)
        return self.h5, self.csv

    def _gather(self) -> dict[str, np.ndarray]:
        starts = self.done()
        if self.next_frame() < self.meta.frames:
            raise ValueError(f"{self.partial}: frames from {self.next_frame()} of {self.meta.frames} are missing")
        parts = [self.load_chunk(s) for s in starts]
        keys = [k for k in parts[0] if not k.startswith("state_")]
        return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def write_hdf5(path: Path, data: dict[str, np.ndarray], meta: SessionMeta, extra: dict[str, Any]) -> Path:
    """The session as one HDF5 file (layout in the module docstring), written as .tmp and renamed."""
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        for key in sorted(data):
            f.create_dataset(key, data=data[key], compression="gzip", compression_opts=4, shuffle=True)
        for key, value in {**meta.__dict__, **extra}.items():
            f.attrs[key] = json.dumps(value) if isinstance(value, dict) else value
    os.replace(tmp, path)
    return path


def read_session(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(datasets, attrs) of a session HDF5."""
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in f}, {k: f.attrs[k] for k in f.attrs}


def write_csv(path: Path, data: dict[str, np.ndarray], names: list[str]) -> Path:
    """One row per frame: frame, timestamp, found, confidence, then ``<kp>_x, <kp>_y, <kp>_z`` (mm,
    the session's ``keypoints``) and the same with ``_raw``; empty cells where not found."""
    cols = ["frame", "timestamp", "found", "confidence"] + [f"{n}_{a}" for n in names for a in "xyz"]
    cols += [f"{n}_{a}_raw" for n in names for a in "xyz"]
    n = len(data["frame"])
    kp = np.concatenate([data["keypoints"].reshape(n, -1), data["keypoints_raw"].reshape(n, -1)], 1)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(",".join(cols) + "\n")
        for i in range(n):
            vals = [str(int(data["frame"][i])), f"{data['timestamp'][i]:.6f}", str(int(data["found"][i])), f"{data['confidence'][i]:.4f}"]
            vals += ["" if not np.isfinite(v) else f"{v:.2f}" for v in kp[i]]
            f.write(",".join(vals) + "\n")
    os.replace(tmp, path)
    return path
