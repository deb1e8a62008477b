"""make bench-synth: labelled samples/s end to end (render, noise, write) per object with 2
workers, region-of-interest rendering beside the naive path (the full 640x480 frame rendered and
passed through the sensor model, then cropped), and beside a bare-pyrender rival in the same run:
2 processes that only draw the same meshes (the object's visuals as nodes moved by set_pose, the
samples' arenas as static meshes uploaded beforehand) at the same crop size, nothing else. The
ratio of our steady samples/s to the rival's frames/s is the cost of everything that is not
drawing. 'steady' excludes worker start-up (timed from the first finished shard)."""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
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


def _rival_scenes(obj: str, count: int, seed: int) -> list[dict]:
    """``count`` real samples' geometry, without rendering: per sample the object's visual
    matrices (V, 4, 4) without scale, its background shapes (camera frame) and crop intrinsics."""
    from synth.generate import shard_rng
    from synth.render import SampleMaker

    skel = skeletons.load(obj)
    maker = SampleMaker(skel, settings_for(skel))
    rng = shard_rng(seed, "rival", 0)
    out = []
    while len(out) < count:
        arena = None if maker.legacy else maker.new_arena(rng)
        sensor = maker.pick_sensor(rng)
        draw, extra = maker.compose(rng, sensor, arena, 0)
        p = maker.pose([draw])[0]
        f = maker.finish(rng, sensor, arena, 0, p, extra)
        _, kc = maker.crop_of(f)
        out.append({"links": f.posed.links, "shapes": f.shapes, "k": kc})
    return out


def _rival_worker(args: tuple[str, int, int]) -> float:
    """One bare pyrender process: frames/s drawing the same meshes, after a warm-up."""
    obj, n, seed = args
    os.environ.setdefault("LP_NUM_THREADS", "1")
    import numpy as np
    import trimesh

    from synth.gl import pyrender, renderer
    from synth.scene import GL_FROM_CV, unit, visuals

    skel = skeletons.load(obj)
    vis = visuals(skel)
    scenes = _rival_scenes(obj, 16, seed)
    scene = pyrender.Scene()
    nodes = []
    for v in vis:
        m = v.mesh.copy()
        m.apply_transform(np.diag([*np.linalg.norm(v.local[:3, :3], axis=0), 1.0]))  # its scale; poses stay rigid
        nodes.append(scene.add(pyrender.Mesh.from_trimesh(m)))
    backgrounds = []
    for sc in scenes:
        parts = [unit(kind).copy().apply_transform(m) for kind, mats in sc["shapes"].items() for m in mats]
        mesh = pyrender.Mesh.from_trimesh(trimesh.util.concatenate(parts)) if parts else None
        backgrounds.append(scene.add(mesh) if mesh is not None else None)
    k0 = scenes[0]["k"]
    cam = pyrender.IntrinsicsCamera(k0.fx, k0.fy, k0.cx, k0.cy, znear=0.05, zfar=20.0)
    scene.add(cam, pose=GL_FROM_CV)
    r = renderer(k0.width, k0.height)

    def frame(i: int, arenas: bool = True) -> np.ndarray:
        sc = scenes[i % len(scenes)]
        for node, v in zip(nodes, vis, strict=True):
            pose = sc["links"][v.link] @ v.local
            pose[:3, :3] /= np.linalg.norm(pose[:3, :3], axis=0)
            scene.set_pose(node, pose)  # the camera frame is the world's, as the backgrounds' (the camera: GL_FROM_CV)
        for j, b in enumerate(backgrounds):
            if b is not None:
                b.mesh.is_visible = arenas and j == i % len(scenes)
        k = sc["k"]
        cam.fx, cam.fy, cam.cx, cam.cy = k.fx, k.fy, k.cx + 0.5, k.cy + 0.5
        return r.render(scene, flags=pyrender.RenderFlags.DEPTH_ONLY)

    for i in range(2 * len(scenes)):  # uploads and warm-up
        frame(i)
    check_draws_object(frame(0, arenas=False))
    t0 = time.perf_counter()
    for i in range(n):
        frame(i)
    return n / (time.perf_counter() - t0)


def check_draws_object(depth: np.ndarray) -> None:
    """Raise unless the rival's frame drawn without its arenas holds the object: until 2026-12-24 the
    rival's object nodes stood behind its camera, so it drew the arenas alone."""
    if not (depth > 0).any():
        raise RuntimeError("bench.synth rival: the object is not in its camera's view")


def rival(obj: str, n: int, workers: int) -> float:
    """Frames/s of ``workers`` bare pyrender processes together (each draws ``n / workers``)."""
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers) as pool:
        return sum(pool.map(_rival_worker, [(obj, n // workers, w) for w in range(workers)]))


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
    ap.add_argument("--no-naive", action="store_true", help="skip the naive full-frame path (short runs)")
    ap.add_argument("--repeats", type=int, default=1, help="alternate ours and the rival this often; median ratio")
    args = ap.parse_args(argv)
    shard = args.n // 8
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{'object':8s} {'crop':>5s} {'path':6s} {'wall/s':>8s} {'steady/s':>9s}")
        for obj in args.objects:
            crop = settings_for(skeletons.load(obj)).crop_px
            res = {}
            for roi in (True,) if args.no_naive else (True, False):
                n = args.n if roi else args.n // 2
                res[roi] = run(obj, n, shard if roi else shard // 2, args.workers, roi, Path(tmp))
                print(f"{obj:8s} {crop:5d} {'roi' if roi else 'naive':6s} {res[roi][0]:8.0f} {res[roi][1]:9.0f}")
            if not args.no_naive:
                print(f"{obj:8s}       speed-up (steady) {res[True][1] / res[False][1]:.1f}x")
            ratios = []
            for rep in range(args.repeats):  # alternate, so that load from elsewhere hits both alike
                ours = res[True][1] if rep == 0 else run(obj, args.n, shard, args.workers, True, Path(tmp))[1]
                bare = rival(obj, args.n, args.workers)
                ratios.append(ours / bare)
                print(f"{obj:8s} {crop:5d} {'bare':6s} {'':8s} {bare:9.0f}   (pyrender only, {args.workers} processes;"
                      f" ours {ours:.0f})")
            print(f"{obj:8s}       ratio to bare pyrender (steady) {statistics.median(ratios):.2f}"
                  + (f" (median of {len(ratios)}: {', '.join(f'{r:.2f}' for r in ratios)})" if len(ratios) > 1 else ""))
            batched, single = reader_rate(Path(tmp) / f"{obj}-roi")
            print(f"{obj:8s}       reader: {batched:,.0f} samples/s random batches of 256, {single:,.0f}/s one at a time")


if __name__ == "__main__":
    main()
