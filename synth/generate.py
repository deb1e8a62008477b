"""Render a split: shards in parallel worker processes (spawn), resumable, any shard range.

Shard k of a split is rendered from its own generator (seed, split, k), so its bytes do not depend
on the number of workers, on which machine renders it, or on interruptions.
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing as mp
import os
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

import skeletons
from synth.settings import SynthSettings, settings_from_dict
from synth.shards import merge_records, plan, shard_record, write_manifest, write_shard

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Job:
    """What to render: a skeleton (name or URDF path), its settings, a split and where to."""

    urdf: str
    settings: SynthSettings
    split: str
    n: int
    out: Path
    seed: int = 0
    package_dirs: tuple[str, ...] = ()
    allow_outside: bool = False


def shard_rng(seed: int, split: str, k: int) -> np.random.Generator:
    """The generator of shard k of a split: the same numbers whoever renders it."""
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(split.encode()), k]))


_worker: dict[str, Any] = {}


def _init(urdf: str, settings: dict[str, Any], package_dirs: tuple[str, ...], allow_outside: bool,
          worker: bool = True) -> None:
    if worker:  # one core each: one llvmpipe raster thread, one torch thread
        os.environ.setdefault("LP_NUM_THREADS", "1")
        import torch

        torch.set_num_threads(1)
    from synth.render import SampleMaker  # imports pyrender: after spawn, inside the worker

    skel = skeletons.load(urdf, package_dirs=package_dirs, allow_outside=allow_outside)
    _worker["maker"] = SampleMaker(skel, settings_from_dict(settings, urdf))


def _render_shard(args: tuple[int, int, int, str, str]) -> dict[str, Any]:
    k, count, seed, split, out = args
    samples = _worker["maker"].samples(shard_rng(seed, split, k), count, shard=k)
    return write_shard(Path(out), k, samples)


def header(job: Job, skel: skeletons.Skeleton) -> dict[str, Any]:
    """Everything that determines the split's bytes, for the manifest."""
    return {"skeleton": skel.name, "urdf": str(job.urdf), "skeleton_sha256": skel.sha256(),
            "keypoints": list(skel.keypoints), "parents": list(skel.parents), "dof_names": list(skel.dof_names),
            "split": job.split, "seed": job.seed, "shard_size": job.settings.shard_size,
            "settings": dataclasses.asdict(job.settings)}


def _as_today(stored: dict[str, Any]) -> dict[str, Any]:
    """A manifest's settings as today's code reads them: a key written before it existed takes its default,
    which is what the code of the day did (frames.background=false: no empty views). Unreadable: as stored."""
    try:
        return dataclasses.asdict(settings_from_dict(stored, "manifest"))
    except ValueError:
        return stored


def generate(job: Job, workers: int = 1, shards: tuple[int, int] | None = None, progress: bool = True,
             on_shard: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Render the shards of ``shards`` (default all) that are not complete yet; returns the manifest.
    ``on_shard`` is called with each new shard's record as it completes."""
    skel = skeletons.load(job.urdf, package_dirs=job.package_dirs, allow_outside=job.allow_outside)
    counts = plan(job.n, job.settings.shard_size)
    write_manifest(job.out, header(job, skel), counts, {"settings": _as_today})
    lo, hi = shards if shards is not None else (0, len(counts))
    if not (0 <= lo <= hi <= len(counts)):
        raise ValueError(f"--shards {lo}:{hi}: the split has shards 0:{len(counts)}")
    todo = [k for k in range(lo, hi) if shard_record(job.out, k) is None]
    done = sum(counts[k] for k in range(lo, hi)) - sum(counts[k] for k in todo)
    for stale in job.out.glob("*.tmp*"):  # leftovers of a killed run
        stale.unlink(missing_ok=True)
    tasks = [(k, counts[k], job.seed, job.split, str(job.out)) for k in todo]
    init_args = (str(job.urdf), dataclasses.asdict(job.settings), tuple(job.package_dirs), job.allow_outside)
    bar = tqdm(total=sum(counts[k] for k in range(lo, hi)), initial=done, unit="sample", disable=not progress,
               desc=f"{skel.name}/{job.split}", smoothing=0.1)
    t0 = time.perf_counter()
    if tasks and workers <= 1:
        _init(*init_args, worker=False)
        for t in tasks:
            rec = _render_shard(t)
            bar.update(rec["count"])
            if on_shard:
                on_shard(rec)
    elif tasks:
        from synth.gl import gl_renderer_name  # the workers' renderer, named once here

        log.info("OpenGL renderer: %s", gl_renderer_name())
        ctx = mp.get_context("spawn")
        with ctx.Pool(min(workers, len(tasks)), initializer=_init, initargs=init_args) as pool:
            for rec in pool.imap_unordered(_render_shard, tasks):
                bar.update(rec["count"])
                if on_shard:
                    on_shard(rec)
    bar.close()
    rendered = sum(counts[k] for k in todo)
    if rendered:
        rate = rendered / (time.perf_counter() - t0)
        log.info("%s/%s: %d samples in %d shards, %.0f samples/s", skel.name, job.split, rendered, len(todo), rate)
    return merge_records(job.out)
