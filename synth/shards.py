"""Split folders: ``manifest.json`` plus HDF5 shards written atomically, and a memory-mapped reader.

A shard is ``shard-KKKKK.h5`` (contiguous, uncompressed datasets, no timestamps: the same bytes
for the same samples) with a record ``shard-KKKKK.json`` (count, bytes, sha256) written before
the shard is renamed into place. Shards are complete when both exist and agree in size.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

MANIFEST = "manifest.json"
FORMAT = "deep-l2s-split/1"


class DataError(RuntimeError):
    """A split folder that does not match what it claims; the message names the file."""


def shard_name(k: int) -> str:
    return f"shard-{k:05d}.h5"


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_shard(folder: Path, k: int, samples: Sequence[dict[str, np.ndarray]]) -> dict[str, Any]:
    """Stack ``samples`` into shard k under a temporary name, record it, rename it into place."""
    final = folder / shard_name(k)
    tmp = final.with_name(final.name + f".tmp{os.getpid()}")
    with h5py.File(tmp, "w", libver="v110", track_order=False) as f:
        for key in samples[0]:
            data = np.stack([s[key] for s in samples])
            f.create_dataset(key, data=data, track_times=False)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    record = {"shard": final.name, "count": len(samples), "bytes": tmp.stat().st_size, "sha256": sha256_file(tmp)}
    _atomic_write_text(final.with_suffix(".json"), json.dumps(record, indent=1))
    os.replace(tmp, final)
    return record


def shard_record(folder: Path, k: int) -> dict[str, Any] | None:
    """The record of a complete shard k, or None when it is missing or unfinished."""
    path, rec = folder / shard_name(k), (folder / shard_name(k)).with_suffix(".json")
    if not (path.is_file() and rec.is_file()):
        return None
    try:
        record = json.loads(rec.read_text())
    except json.JSONDecodeError:
        return None
    return record if record.get("bytes") == path.stat().st_size else None


def plan(n: int, shard_size: int) -> list[int]:
    """Sample counts per shard: full shards, then the remainder."""
    counts = [shard_size] * (n // shard_size)
    return counts + ([n % shard_size] if n % shard_size else [])


def _differences(old: Any, new: Any, where: str) -> list[str]:
    """Leaf keys whose values differ, as 'key: stored vs new'."""
    if isinstance(old, dict) and isinstance(new, dict):
        return [d for k in sorted(set(old) | set(new)) for d in _differences(old.get(k), new.get(k), f"{where}.{k}")]
    return [] if old == new else [f"{where}: {old!r} stored vs {new!r} now"]


def write_manifest(folder: Path, header: dict[str, Any], counts: list[int],
                   complete: dict[str, Callable[[Any], Any]] | None = None) -> dict[str, Any]:
    """Create the manifest, or check that an existing one was made with the same settings; ``complete``: per
    header key, what a stored value means today (settings written before a key existed: that key's default)."""
    path = folder / MANIFEST
    manifest = {"format": FORMAT, **header, "num_samples": sum(counts),
                "shards": [{"name": shard_name(k), "count": c, "sha256": None} for k, c in enumerate(counts)]}
    manifest = json.loads(json.dumps(manifest))  # tuples -> lists, as stored
    if path.is_file():
        old = json.loads(path.read_text())
        for key in ("format", *header, "num_samples"):
            stored = old.get(key)
            if complete and key in complete and stored is not None:
                stored = json.loads(json.dumps(complete[key](stored)))
            diff = _differences(stored, manifest.get(key), key)
            if diff:
                raise DataError(f"{path}: made with other settings ({'; '.join(diff[:3])}); "
                                "use another --out or remove the folder")
        return old
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write_text(path, json.dumps(manifest, indent=1))
    return manifest


def merge_records(folder: Path) -> dict[str, Any]:
    """Copy every complete shard's checksum into the manifest (idempotent)."""
    path = folder / MANIFEST
    manifest = json.loads(path.read_text())
    for k, entry in enumerate(manifest["shards"]):
        rec = shard_record(folder, k)
        if rec is not None:
            entry["sha256"] = rec["sha256"]
            entry["bytes"] = rec["bytes"]
    _atomic_write_text(path, json.dumps(manifest, indent=1))
    return manifest


def read_manifest(folder: Path) -> dict[str, Any]:
    path = Path(folder) / MANIFEST
    if not path.is_file():
        raise DataError(f"{path}: no manifest; is {folder} a split folder made by python -m synth?")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: not valid JSON ({e})") from None
    if manifest.get("format") != FORMAT:
        raise DataError(f"{path}: format {manifest.get('format')!r}, expected {FORMAT!r}")
    return manifest


def verify(folder: Path) -> list[str]:
    """Problems of a split folder, one line each (empty: every shard is present and intact)."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    problems = []
    for k, entry in enumerate(manifest["shards"]):
        path = folder / entry["name"]
        rec = shard_record(folder, k)
        if not path.is_file():
            problems.append(f"{path}: missing")
        elif rec is None:
            problems.append(f"{path}: unfinished or truncated (no matching record)")
        elif sha256_file(path) != (entry.get("sha256") or rec["sha256"]):
            problems.append(f"{path}: checksum differs from the manifest")
        elif rec["count"] != entry["count"]:
            problems.append(f"{path}: holds {rec['count']} samples, manifest says {entry['count']}")
    return problems


def _memmap(path: Path, ds: h5py.Dataset) -> np.ndarray:
    offset = ds.id.get_offset()
    if offset is None or ds.chunks is not None or ds.compression is not None:
        return ds[()]  # not contiguous on disk: read it whole
    return np.memmap(path, mode="r", dtype=ds.dtype, shape=ds.shape, offset=offset)


class Split:
    """Random access to a split folder, memory-mapped; checked against its manifest on open.

    ``split[i]`` is one sample (a dict of arrays); ``split.batch(indices)`` gathers many at once.
    """

    def __init__(self, folder: str | os.PathLike, skeleton_sha256: str | None = None, check: bool = True):
        self.folder = Path(folder)
        self.manifest = read_manifest(self.folder)
        if skeleton_sha256 is not None and self.manifest.get("skeleton_sha256") != skeleton_sha256:
            raise DataError(f"{self.folder / MANIFEST}: made from skeleton {self.manifest.get('skeleton')!r} with "
                            f"sha256 {str(self.manifest.get('skeleton_sha256'))[:12]}..., not the one it is read with")
        self.arrays: list[dict[str, np.ndarray]] = []
        counts = []
        for k, entry in enumerate(self.manifest["shards"]):
            path = self.folder / entry["name"]
            rec = shard_record(self.folder, k)
            if rec is None:
                raise DataError(f"{path}: missing, unfinished or truncated; run python -m synth verify {self.folder}")
            if check and sha256_file(path) != (entry.get("sha256") or rec["sha256"]):
                raise DataError(f"{path}: checksum differs from the manifest")
            try:
                with h5py.File(path, "r") as f:
                    self.arrays.append({key: _memmap(path, f[key]) for key in f})
            except OSError as e:
                raise DataError(f"{path}: unreadable HDF5 ({e})") from None
            counts.append(rec["count"])
        self.offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.keys = tuple(self.arrays[0]) if self.arrays else ()

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def _locate(self, i: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if np.any((i < 0) | (i >= len(self))):
            raise IndexError(f"{self.folder}: index out of range 0..{len(self) - 1}")
        shard = np.searchsorted(self.offsets, i, side="right") - 1
        return shard, i - self.offsets[shard]

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        (s,), (j,) = self._locate(np.array([i]))
        return {key: np.asarray(a[j]) for key, a in self.arrays[s].items()}

    def batch(self, indices: Sequence[int] | np.ndarray, keys: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Samples ``indices`` stacked per key, in the order given."""
        idx = np.asarray(indices, dtype=np.int64)
        shard, local = self._locate(idx)
        keys = keys or self.keys
        first = self.arrays[int(shard[0])] if len(idx) else self.arrays[0]
        out = {key: np.empty((len(idx), *first[key].shape[1:]), first[key].dtype) for key in keys}
        for s in np.unique(shard):
            for key in keys:
                if self.arrays[s][key].shape[1:] != out[key].shape[1:]:
                    raise DataError(f"{self.folder}: {key!r} is {self.arrays[s][key].shape[1:]} in shard {s} but "
                                    f"{out[key].shape[1:]} in shard {int(shard[0])} (cameras differ by shard); "
                                    "read these samples one at a time")
            sel = shard == s
            order = np.argsort(local[sel])  # ascending reads are kinder to the page cache
            rows = local[sel][order]
            where = np.flatnonzero(sel)[order]
            for key in keys:
                out[key][where] = self.arrays[s][key][rows]
        return out
