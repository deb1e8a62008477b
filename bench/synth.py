"""make bench-synth: labelled samples/s end to end (render, noise, write) per object with 2
workers, region-of-interest rendering beside the naive path (the full 640x480 frame rendered and
passed through the sensor model, then cropped), in the same run. 'steady' excludes worker
start-up (timed from the first finished shard)."""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import skeletons
from synth.generate import Job, generate
from synth.settings import settings_for
from synth.shards import Split


def run(obj: str, n: int, shard: int, workers: int, roi: bool, root: Path) -> tuple[float, float]:
    """(wall samples/s including start-up, steady samples/s after the first shard)."""
    skel = skeletons.load(obj)
    settings = settings_for(skel, [f"shard_size={shard}", f"roi_render={str(roi).lower()}"])
    out = root / f"{obj}-{'roi' if roi else 'naive'}"
    shutil.rmtree(out, ignore_errors=True)
    stamps: list[tuple[float, int]] = []
    t0 = time.perf_counter()
    generate(Job(obj, settings, "bench", n, out), workers, progress=False,
             on_shard=lambda rec: stamps.append((time.perf_counter(), rec["count"])))
    wall = n / (time.perf_counter() - t0)
    first = stamps[0][0]
    steady = sum(c for _, c in stamps[1:]) / max(stamps[-1][0] - first, 1e-9)
    return wall, steady


def reader_rate(folder: Path, batch: int = 256, repeats: int = 5) -> float:
    """Random-access samples/s of the memory-mapped reader (warm page cache), median of runs."""
    split = Split(folder)
    rng = np.random.default_rng(0)
    rates = []
    for _ in range(repeats):
        idx = rng.integers(0, len(split), 20 * batch)
        t0 = time.perf_counter()
        for i in range(0, len(idx), batch):
            split.batch(idx[i : i + batch])
        rates.append(len(idx) / (time.perf_counter() - t0))
    single = rng.integers(0, len(split), 2000)
    t0 = time.perf_counter()
    for i in single:
        split[int(i)]
    return statistics.median(rates), len(single) / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", nargs="+", default=["mouse", "fish", "hand"])
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    shard = args.n // 8
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{'object':8s} {'crop':>5s} {'path':6s} {'wall/s':>8s} {'steady/s':>9s}")
        for obj in args.objects:
            crop = settings_for(skeletons.load(obj)).crop_px
            res = {}
            for roi in (True, False):
                n = args.n if roi else args.n // 2
                res[roi] = run(obj, n, shard if roi else shard // 2, args.workers, roi, Path(tmp))
                print(f"{obj:8s} {crop:5d} {'roi' if roi else 'naive':6s} {res[roi][0]:8.0f} {res[roi][1]:9.0f}")
            print(f"{obj:8s}       speed-up (steady) {res[True][1] / res[False][1]:.1f}x")
            batched, single = reader_rate(Path(tmp) / f"{obj}-roi")
            print(f"{obj:8s}       reader: {batched:,.0f} samples/s random batches of 256, {single:,.0f}/s one at a time")


if __name__ == "__main__":
    main()
