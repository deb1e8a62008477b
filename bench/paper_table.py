"""python -m bench.paper_table [--preset fast] [--size table] [--objects mouse fish hand] [--seeds 0 1 2]

The paper's protocol on the synthetic benchmark in one command (``make paper-table``): per object,
render the data, train baseline, Deep Prior, para, para-dof and seq, evaluate on the test split,
then write RESULTS.md (tables beside the paper's real-data figures, curves, overlays, FPS, the
seq roll-in ablation, free against constrained twists) with the commit and each step's time.
Every step is the command a user would type, run as a subprocess and timed.

Seeds: seed 0 trains every method (runs-<size>/, results/); each further seed trains the methods of
the targets, baseline, para and seq (runs-<size>/seed-<s>/, results/seed-<s>/). The targets are
the mean over the seeds found, with a paired bootstrap 95% interval over test frames; seeds may run
as separate invocations (``--seeds 1 --resume``), and the table uses every seed evaluated so far.
"""

from __future__ import annotations

import argparse
import dataclasses
import fcntl
import json
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench.stats import Ratio, paired_ratio
from infer.evaluate import ERRORS
from infer.report import has_swaps, network_fps_cells, swaps_cell
from train.methods import METHODS, NAMES

OBJECTS = ("mouse", "fish", "hand")

# The paper's Tables 5-7: mean keypoint error (mm) on its *real* data sets (mouse and fish of
# Xu et al. 2016, NYU hand on 14 joints), not on this synthetic benchmark.
PAPER = {
    "mouse": {"Lie-X": 6.67, "Deep prior": 8.14, "CNN-baseline": 8.24, "deep-L2S-para": 7.92, "deep-L2S-seq": 6.35},
    "fish": {"Lie-X": 0.68, "Deep prior": 0.79, "CNN-baseline": 0.78, "deep-L2S-para": 0.75, "deep-L2S-seq": 0.66},
    "hand": {"CNNs (Tompson et al.)": 21.00, "Deep prior": 20.00, "Deep model (Zhou et al.)": 16.90,
             "Feedback loop": 16.50, "Lie-X": 14.59, "CNN-baseline": 16.13, "deep-L2S-para": 15.84, "deep-L2S-seq": 14.15},
}
SEQ_GAIN, SEQ_FPS = 0.85, 60.0  # the targets: seq <= 0.85 x para, >= 60 FPS at batch 1
SEED_METHODS = ("baseline", "para", "seq")  # what seeds after the first train: the targets' methods


@dataclass
class Step:
    name: str
    argv: list[str]
    seconds: float = 0.0
    log: list[str] = field(default_factory=list)
    commit: str = ""  # of the invocation that ran it
    started: str = ""


STEPS = "steps.json"  # in the results folder: every finished step, so --resume can reuse it


def load_done(results: Path) -> dict[str, Step]:
    path = results / STEPS
    if not path.is_file():
        return {}
    return {d["name"]: Step(**d) for d in json.loads(path.read_text())}


def save_step(results: Path, step: Step) -> None:
    """Record one finished step in ``results``' steps.json: read, updated and
    replaced under a lock, so invocations side by side (``bench.fullframe --no-measure`` on two objects)
    keep each other's steps (each used to write back the record it had read at its start: the last one won), and an
    invocation without ``--resume`` keeps the steps of earlier ones."""
    results.mkdir(parents=True, exist_ok=True)
    with open(results / f"{STEPS}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = load_done(results)
        done[step.name] = step
        tmp = results / f"{STEPS}.tmp"
        tmp.write_text(json.dumps([dataclasses.asdict(s) for s in done.values()], indent=1))
        tmp.replace(results / STEPS)


def run_step(step: Step, env: dict[str, str]) -> None:
    """Run one command; its last output lines (a run's summary) stay in steps.json; a failure stops the table."""
    print(f"\n== {step.name}: {' '.join(step.argv)}", flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *step.argv], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    step.seconds = time.perf_counter() - t0
    step.log = proc.stdout.strip().splitlines()[-3:]
    print(proc.stdout[-2000:], flush=True)
    print(f"== {step.name}: {step.seconds:.0f} s", flush=True)
    if proc.returncode != 0:
        raise SystemExit(f"paper-table: step {step.name!r} failed (exit {proc.returncode}); see the output above")


def seed_dirs(seed: int, runs: Path, results: Path) -> tuple[Path, Path]:
    """(runs root, results folder) of one seed: seed 0 the plain ones, as before seeds existed."""
    return (runs, results) if seed == 0 else (runs / f"seed-{seed}", results / f"seed-{seed}")


def seed_tag(seed: int) -> str:
    """What a seed's step names end with (seed 0: nothing, as before seeds existed)."""
    return "" if seed == 0 else f" (seed {seed})"


SEED_TAG = re.compile(r" \(seed (\d+)\)$")  # seed_tag's text, read back


def plan(obj: str, preset: str, size: str, data: Path, runs: Path, results: Path, workers: int,
         seeds: Sequence[int] = (0,)) -> list[Step]:
    steps = [Step(f"{obj}: synth", ["-m", "synth", "all", "--object", obj, "--size", size, "--root", str(data),
                                    "--workers", str(workers), "--quiet"])]
    for seed in seeds:
        sruns, sres = seed_dirs(seed, runs, results)
        tag, extra = seed_tag(seed), ([] if seed == 0 else [f"seed={seed}"])
        where = [f"data={data}", f"runs={sruns}", *extra]
        steps += [Step(f"{obj}: train {m}{tag}", ["-m", "train", "--object", obj, "--method", m, "--preset", preset, "--quiet", *where])
                  for m in (NAMES if seed == 0 else SEED_METHODS)]
        steps.append(Step(f"{obj}: eval{tag}", ["-m", "infer", "eval", "--object", obj, "--preset", preset, "--runs", str(sruns),
                                                "--data", str(data), "--out", str(sres)]))
    return steps


def seed_folders(root: Path) -> list[tuple[int, Path]]:
    """(seed, folder) of every seed under a runs or results root (:func:`seed_dirs`' layout)."""
    return [(0, root)] + [(int(f.name.split("-")[1]), f) for f in sorted(root.glob("seed-*"))]


def seed_errors(obj: str, results: Path) -> dict[int, dict[str, np.ndarray]]:
    """Per seed evaluated so far: each method's per-frame test errors (infer.evaluate's errors.npz)."""
    out = {}
    for seed, folder in seed_folders(results):
        path = folder / obj / ERRORS
        if path.is_file():
            with np.load(path) as z:
                out[seed] = {k: z[k] for k in z.files}
    return out


def seed_fps(obj: str, results: Path, method: str) -> dict[int, float]:
    """Per seed evaluated so far: the method's network FPS at batch 1 in that seed's eval. Each eval
    times the network once, beside whatever else ran: their median is the figure."""
    out = {}
    for seed, folder in seed_folders(results):
        path = folder / obj / "results.json"
        if path.is_file():
            r = json.loads(path.read_text())["methods"].get(method)
            if r is not None:
                out[seed] = float(r["fps_batch1"])
    return out


def ratio_over_seeds(errs: dict[int, dict[str, np.ndarray]], a: str, b: str) -> Ratio | None:
    seeds = [s for s in sorted(errs) if a in errs[s] and b in errs[s]]
    if not seeds:
        return None
    return paired_ratio([errs[s][a] for s in seeds], [errs[s][b] for s in seeds])


def commit() -> str:
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return sha + (" (with uncommitted changes)" if dirty else "")


def _f(x: float | None, nd: int = 2) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def object_section(obj: str, res: dict[str, Any], seq_rollins: dict[int, dict[str, float]], results: Path,
                   in_view: np.ndarray | None = None) -> tuple[list[str], list[str]]:
    """RESULTS.md's section of one object, and its lines of the target check; ``in_view`` (per test
    frame, :func:`all_in_view`) splits the ratios by whether every keypoint is in view."""
    table_set = res.get("table_set", "all")
    m = {name: {**r, **r["sets"][table_set]} for name, r in res["methods"].items()}  # the table's keypoint set only
    chain = has_swaps(res["methods"])
    lines = [f"## {obj}", "",
             f"Synthetic test split, {res['test_frames']} frames"
             + (" (the hand's keypoint set is NYU's 14 joints everywhere, as the paper's Table 7)" if table_set == "nyu14" else "")
             + ". Right-hand column: **the paper's figures on its real data set, another data set**: they show the trend, not a target. "
             "Network FPS: the network alone on prepared crops, through ONNX Runtime; pipeline FPS: detection, crops and network on "
             "full frames. Full frames: test_full through the geometric detector alone, as these runs have no learned detector or "
             "verifier beside them (with them, on the full-frame benchmark's runs: \"Full frames and tracking\" below).",
             "",
             "| method | ours: mean (mm) | median (mm) | " + ("head and tail swapped | " if chain else "")
             + "full frames: mean over found (found) | network FPS b=1 | network FPS b=64 | pipeline FPS b=1 | paper, real data (mm) |",
             "|---|---|---|" + ("---|" if chain else "") + "---|---|---|---|---|"]
    for meth in NAMES:
        if meth not in m:
            continue
        r, ff = m[meth], m[meth].get("full_frames") or {}
        full = "-" if ff.get("mean_mm_found") is None else f"{ff['mean_mm_found']:.2f} ({ff['found']}/{ff['frames_with_object']})"
        pipe = ff.get("pipeline_fps_batch1")
        paper = PAPER[obj].get(METHODS[meth].paper or "")
        lines.append(f"| {METHODS[meth].label} | {_f(r['mean_mm'])} | {_f(r['median_mm'])} | "
                     + (f"{swaps_cell(r.get('swapped'))} | " if chain else "")
                     + f"{full} | {network_fps_cells(r)} | {'-' if pipe is None else f'{pipe:.0f}'} | {_f(paper)} |")
    others = [f"{k} {v:.2f}" for k, v in PAPER[obj].items() if k not in {x.paper for x in METHODS.values()}]
    lines += ["", f"Other methods in the paper's table (real data): {', '.join(others)}.", ""]
    rel = results.name + "/" + obj
    lines += [f"![largest keypoint error per frame]({rel}/cdf_max.png) ![mean keypoint error per frame]({rel}/cdf_mean.png)", "",
              f"Overlays (ground truth black, baseline blue, para red, seq green): ![gallery]({rel}/gallery.png)", "",
              f"seq refining para keypoint by keypoint, the frame it improved most: ![seq]({rel}/seq_refinement.png)", "",
              f"Worst frames per method: ![worst]({rel}/worst.png)", ""]
    errs = seed_errors(obj, results)
    views = view_rows(errs, in_view)
    lines += seeds_section(errs, seq_rollins) + view_lines(views)
    seen = next((v for v in views if v.label == IN_VIEW), None)
    checks = []
    for a, b, limit, what in (("seq", "para", SEQ_GAIN, f"seq / para <= {SEQ_GAIN}"), ("para", "baseline", 1.0, "para / baseline <= 1")):
        r = ratio_over_seeds(errs, a, b)
        if r is not None:
            in_r = None if seen is None else seen.ratios[(a, b)]
            checks.append(f"| {obj} | {what} | {r} (mean of {r.seeds} seed{'s' * (r.seeds > 1)}; "
                          f"{m[a]['mean_mm']:.2f} / {m[b]['mean_mm']:.2f} mm at seed 0"
                          + ("" if in_r is None else f"; {in_r.value:.3f} on the {seen.n} frames with every keypoint in view")
                          + f") | {_verdict(r, limit)} |")
    fps = seed_fps(obj, results, "seq")
    if fps:
        f1 = float(np.median(list(fps.values())))
        each = ", ".join(f"{v:.0f}" for _, v in sorted(fps.items()))
        checks.append(f"| {obj} | seq >= {SEQ_FPS:.0f} network FPS, batch 1 | {f1:.0f} FPS (median of the {len(fps)} seeds' evals: "
                      f"{each}) | {'met' if f1 >= SEQ_FPS else '**missed**'} |")
    return lines, checks


def _verdict(r: Ratio, limit: float) -> str:
    if r.high <= limit:
        return "met (the whole interval)"
    if r.value <= limit:
        return "met by the mean; the interval crosses the limit"
    return "**missed**"


def seeds_section(errs: dict[int, dict[str, np.ndarray]], rollins: dict[int, dict[str, float]]) -> list[str]:
    """Test mean per method and seed, and seq's roll-in ablation per seed."""
    if not errs:
        return []
    seeds = sorted(errs)
    lines = ["Per seed (test split, mean mm over the table's keypoint set):", "",
             "| method | " + " | ".join(f"seed {s}" for s in seeds) + " | mean |", "|---|" + "---|" * (len(seeds) + 1)]
    for meth in NAMES:
        vals = [float(errs[s][meth].mean()) if meth in errs[s] else None for s in seeds]
        got = [v for v in vals if v is not None]
        if got:
            lines.append(f"| {METHODS[meth].label} | " + " | ".join(_f(v) for v in vals) + f" | {np.mean(got):.2f} |")
    if rollins:
        names = ("learned", "reference", "dagger")
        lines += ["", "Seq roll-in ablation per seed (validation split, mean mm; the same seeds):", "",
                  "| seed | para alone | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
        for seed, v in sorted(rollins.items()):
            lines.append(f"| {seed} | {_f(v.get('para'))} | " + " | ".join(_f(v.get(k)) for k in names) + " |")
    return lines + [""]


def all_in_view(res: dict[str, Any], test_dir: Path) -> np.ndarray | None:
    """Per test frame (N,): is every keypoint of the table's set in view (synth's ``visible``: no
    surface in front of it)? None without the split."""
    from synth.shards import Split

    if not (test_dir / "manifest.json").is_file():
        return None
    split = Split(test_dir)
    vis = split.batch(np.arange(len(split)), keys=("visible",))["visible"].astype(bool)
    names = res["sets"]["all"]
    return vis[:, [names.index(n) for n in res["sets"][res.get("table_set", "all")]]].all(1)


IN_VIEW = "every keypoint in view"
TARGET_PAIRS = (("seq", "para"), ("para", "baseline"))  # the targets' ratios


@dataclass(frozen=True)
class ViewRow:
    """Test frames of one kind (every keypoint in view, or one hidden): their count, the mean of
    baseline, para and seq over the seeds, and the ratios of :data:`TARGET_PAIRS`."""

    label: str
    n: int
    means: list[float | None]
    ratios: dict[tuple[str, str], Ratio | None]


def view_rows(errs: dict[int, dict[str, np.ndarray]], in_view: np.ndarray | None) -> list[ViewRow]:
    """The targets' ratios apart on frames with every keypoint in view and on frames with one hidden
    (behind the body or the arena), over the same seeds: a local patch cannot show a hidden keypoint.
    None of them without a mask that fits every seed's errors."""
    if in_view is None or not errs or any(len(e) != len(in_view) for d in errs.values() for e in d.values()):
        return []
    rows = []
    for label, mask in ((IN_VIEW, in_view), ("a keypoint hidden", ~in_view)):
        if mask.sum() < 2:
            continue
        sub = {s: {m: e[mask] for m, e in d.items()} for s, d in errs.items()}
        means = [np.mean([sub[s][m].mean() for s in sub if m in sub[s]]) if any(m in sub[s] for s in sub) else None
                 for m in ("baseline", "para", "seq")]
        rows.append(ViewRow(label, int(mask.sum()), means, {(a, b): ratio_over_seeds(sub, a, b) for a, b in TARGET_PAIRS}))
    return rows


def view_lines(rows: list[ViewRow]) -> list[str]:
    """RESULTS.md's table of :func:`view_rows` (nothing without rows)."""
    if not rows:
        return []
    lines = ["The same seeds, test frames apart by whether every keypoint of the table's set is in view "
             "(a keypoint behind the body or a wall is hidden; seq's local patches cannot show it):", "",
             "| frames | n | baseline (mm) | para (mm) | seq (mm) | seq / para | para / baseline |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.label} | {r.n} | " + " | ".join(_f(m) for m in r.means) + " | "
                     + " | ".join("-" if q is None else str(q) for q in (r.ratios[p] for p in TARGET_PAIRS)) + " |")
    return lines + [""]


def view_section(errs: dict[int, dict[str, np.ndarray]], in_view: np.ndarray | None) -> list[str]:
    """:func:`view_lines` of :func:`view_rows`."""
    return view_lines(view_rows(errs, in_view))


def twists_section(all_res: dict[str, dict[str, Any]]) -> list[str]:
    lines = ["## Free against constrained twists", "",
             "deep-L2S-para with a free SE(3) twist per keypoint (the paper's) against the URDF's own joints within "
             "their limits (plus a root twist and a global scale), same net, same data; test split mean mm.", "",
             "| object | free twists | URDF joints | ratio |", "|---|---|---|---|"]
    for obj, res in all_res.items():
        m = res["methods"]
        if "para" in m and "para-dof" in m:
            ts = res.get("table_set", "all")
            a, b = m["para"]["sets"][ts]["mean_mm"], m["para-dof"]["sets"][ts]["mean_mm"]
            lines.append(f"| {obj} | {a:.2f} | {b:.2f} | {b / a:.2f} |")
    return lines + [""]


def logged_metrics(step: Step | None) -> dict[str, Any] | None:
    """The metrics a train step printed last (``<run folder>: {json}``), as steps.json keeps them."""
    for line in reversed(step.log if step is not None else []):
        _, sep, tail = line.partition(": {")
        if sep:
            try:
                return json.loads("{" + tail)
            except json.JSONDecodeError:
                continue
    return None


def rollin_ablation(obj: str, runs: Path, preset: str, done: dict[str, Step] | None = None) -> dict[int, dict[str, float]]:
    """Per seed with a seq run: para's validation error and each roll-in's, from seq's metrics.json; where the
    run is not on this machine, from what its para and seq steps printed (steps.json)."""
    out, done = {}, done or {}
    logged = {int(m.group(1)) for n in done if (m := SEED_TAG.search(n))}
    for seed in sorted({s for s, _ in seed_folders(runs)} | logged):
        path = seed_dirs(seed, runs, Path())[0] / obj / f"seq-{preset}" / "metrics.json"
        if path.is_file():
            m = json.loads(path.read_text())
            para, vals = m["para_val_mean_mm"], m.get("rollin_ablation", {}).get("val_mean_mm", {})
        else:
            seq, para_m = (logged_metrics(done.get(f"{obj}: train {m}{seed_tag(seed)}")) for m in ("seq", "para"))
            vals = (seq or {}).get("rollin_ablation", {}).get("val_mean_mm", {})
            para = (para_m or {}).get("val_mean_mm")
        if vals and para is not None:
            out[seed] = {"para": para, **vals}
    return out


def write_results(path: Path, args: argparse.Namespace, steps: list[Step], all_res: dict[str, dict[str, Any]],
                  runs: Path, started: str, sha: str) -> None:
    total = sum(s.seconds for s in steps)
    lines = ["# Results: the paper's tables on the synthetic benchmark", "",
             f"Made by `make paper-table PRESET={args.preset}` (`python -m bench.paper_table --preset {args.preset} --size {args.size}`), "
             f"last invoked {started} at commit `{sha}`, on {platform.node() or 'this machine'} "
             f"({os.cpu_count()} cores, {platform.processor() or platform.machine()}, no GPU unless stated). "
             f"Whole run: **{total / 60:.1f} minutes**.", "",
             "Each step below says which invocation ran it (`--resume` reuses finished steps of an earlier one).", "",
             "All figures of ours are on synthetic data from `synth/` (the paper's real data sets are not "
             "redistributable); the paper's figures are quoted beside them for the trend only.", ""]
    sections, checks = [], []
    for obj, res in all_res.items():
        in_view = all_in_view(res, Path(args.data or f"data-{args.size}") / obj / "test")
        s, c = object_section(obj, res, rollin_ablation(obj, runs, args.preset, {st.name: st for st in steps}), Path(args.results), in_view)
        sections += s
        checks += c
    lines += ["## Targets", "", "| object | target | measured | |", "|---|---|---|---|", *checks, ""]
    lines += sections + twists_section(all_res)
    lines += ["## Steps and their times", "", "| step | command | seconds | run by |", "|---|---|---|---|"]
    lines += [f"| {s.name} | `python {' '.join(s.argv)}` | {s.seconds:.0f} | {s.started}, `{s.commit[:10]}` |" for s in steps]
    lines += [f"| total | | {total:.0f} | |", ""]
    path.write_text("\n".join(lines) + kept_sections(path))


def kept_sections(path: Path) -> str:
    """The sections of ``path`` that other benchmarks write between their markers (bench.fullframe's
    full frames and tracking), to be kept when the paper's tables are written again."""
    from bench.fullframe import BEGIN, END

    text = path.read_text() if path.is_file() else ""
    if BEGIN not in text or END not in text:
        return ""
    return "\n" + text[text.index(BEGIN): text.index(END) + len(END)] + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.paper_table", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="fast")
    ap.add_argument("--size", default="table", help="synth size: table (CPU, ~1 h) or full (the paper's sizes)")
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=OBJECTS)
    ap.add_argument("--data", help="data root (default data-<size>)")
    ap.add_argument("--runs", help="runs root (default runs-<size>)")
    ap.add_argument("--results", default="results", help="folder of the per-object reports and images")
    ap.add_argument("--out", default="RESULTS.md")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0],
                    help="training seeds; seed 0 trains every method, others baseline, para and seq (default: 0)")
    ap.add_argument("--resume", action="store_true", help="reuse the steps an earlier invocation finished (results/steps.json)")
    ap.add_argument("--redo", nargs="*", default=[], help="with --resume, run again the steps whose name contains any of these words")
    args = ap.parse_args(argv)
    env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
    started, sha = time.strftime("%Y-%m-%d %H:%M %Z"), commit()  # the code that runs, before anyone edits it
    data, runs, results = Path(args.data or f"data-{args.size}"), Path(args.runs or f"runs-{args.size}"), Path(args.results)
    steps: list[Step] = []
    all_res: dict[str, dict[str, Any]] = {}
    done = load_done(results) if args.resume else {}
    for obj in args.objects:
        todo = plan(obj, args.preset, args.size, data, runs, results, args.workers, args.seeds)
        for i, step in enumerate(todo):
            old = done.get(step.name)
            if old is not None and old.argv == step.argv and not any(w in step.name for w in args.redo):
                todo[i] = old
                print(f"== {step.name}: done by the invocation of {old.started} ({old.seconds:.0f} s)", flush=True)
                continue
            step.commit, step.started = sha, started
            run_step(step, env)
            done[step.name] = step
            save_step(results, step)
        steps += [old for name, old in done.items() if name.startswith(f"{obj}: ") and old not in todo] + todo
        all_res[obj] = json.loads((results / obj / "results.json").read_text())
        write_results(Path(args.out), args, steps, all_res, runs, started, sha)  # a partial table survives a later failure
    print(Path(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
