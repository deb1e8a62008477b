"""RESULTS.md's target check: ratios over seeds and verdicts against hand-computed figures, one keypoint set per table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.stats import bootstrap

from bench.paper_table import PAPER, object_section, seed_dirs, twists_section, view_section
from bench.stats import paired_ratio


def _errors(results: Path, obj: str, seed: int, fps: dict[str, float] | None = None, **methods: np.ndarray) -> None:
    """A seed's eval: its errors.npz and (``fps``: method -> network FPS at batch 1) its results.json."""
    folder = seed_dirs(seed, Path("runs"), results)[1] / obj
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / "errors.npz", **methods)
    if fps is not None:
        (folder / "results.json").write_text(json.dumps({"methods": {k: {"fps_batch1": v} for k, v in fps.items()}}))


def _frames(mean: float, n: int = 400, seed: int = 0) -> np.ndarray:
    """Per-frame errors of exactly this mean."""
    e = np.random.default_rng(seed).gamma(4.0, 0.25, n)
    return mean * e / e.mean()


def _method(mean: float, fps1: float = 100.0) -> dict:
    full = {"frames_with_object": 10, "found": 9, "found_rate": 0.9, "mean_mm_found": mean + 2, "pipeline_fps_batch1": 30.0}
    return {"sets": {"all": {"mean_mm": mean, "median_mm": mean * 0.8}, "nyu14": {"mean_mm": mean + 1.0, "median_mm": mean}},
            "fps_batch1": fps1, "fps_batch64": 10 * fps1, "full_frames": full}


def test_targets_are_the_mean_over_seeds_with_a_paired_interval(tmp_path: Path) -> None:
    res = {"test_frames": 400, "table_set": "all", "methods": {"baseline": _method(6.0), "para": _method(5.0),
                                                               "seq": _method(4.0, fps1=59.0), "para-dof": _method(7.5)}}
    base = _frames(1.0)
    for seed, (b, p, q) in enumerate(((6.0, 5.0, 4.0), (6.0, 5.4, 4.2))):  # seed 1: a weaker para, so seeds matter
        _errors(tmp_path, "mouse", seed, {"seq": (59.0, 64.0)[seed]}, baseline=b * base, para=p * base,
                seq=q * base * _frames(1.0, seed=9 + seed))
    lines, checks = object_section("mouse", res, {}, tmp_path)
    seq_mean = (4.0 * base * _frames(1.0, seed=9) + 4.2 * base * _frames(1.0, seed=10)) / 2
    want = seq_mean.mean() / (5.2 * base).mean()
    assert checks[0].startswith(f"| mouse | seq / para <= 0.85 | {want:.3f} [")  # the seeds' per-frame mean, then the ratio
    assert "(mean of 2 seeds; 4.00 / 5.00 mm at seed 0)" in checks[0]
    assert checks[1].startswith(f"| mouse | para / baseline <= 1 | {5.2 / 6.0:.3f} [{5.2 / 6.0:.3f}, {5.2 / 6.0:.3f}]")
    assert checks[1].endswith("| met (the whole interval) |")
    assert "| 62 FPS (median of the 2 seeds' evals: 59, 64) | met |" in checks[2]  # one eval beside other work: 59
    assert "| deep-L2S-para (free twists) | 5.00 | 5.40 | 5.20 |" in lines
    seq_row = next(row for row in lines if row.startswith("| deep-L2S-seq |"))
    assert seq_row.endswith(f"| {PAPER['mouse']['deep-L2S-seq']:.2f} |")  # the paper's real-data figure beside ours
    assert "| 8.00 (9/10) | 100 | 1000 | 30 |" in next(row for row in lines if row.startswith("| CNN-baseline |"))
    assert "| mouse | 5.00 | 7.50 | 1.50 |" in twists_section({"mouse": res})


def test_hand_rows_use_nyu14_everywhere_and_a_missed_gain_is_flagged(tmp_path: Path) -> None:
    res = {"test_frames": 400, "table_set": "nyu14", "methods": {"baseline": _method(15.0), "para": _method(16.0), "seq": _method(15.5)}}
    _errors(tmp_path, "hand", 0, baseline=_frames(16.0, seed=1), para=_frames(17.0, seed=1), seq=_frames(16.5, seed=1))
    lines, checks = object_section("hand", res, {}, tmp_path)
    assert "0.971 [0.971, 0.971] (mean of 1 seed; 16.50 / 17.00 mm at seed 0) | **missed**" in checks[0]  # NYU-14 means
    assert "| **missed** |" in checks[1]
    assert next(row for row in lines if row.startswith("| deep-L2S-seq |")).startswith("| deep-L2S-seq | 16.50 | 15.50 |")


def test_paired_interval_matches_scipys_bootstrap_and_pairing_narrows_it() -> None:
    rng = np.random.default_rng(4)
    hard = rng.gamma(2.0, 3.0, 500)  # frame difficulty, shared by both methods
    a, b = 0.8 * hard + rng.normal(0, 0.2, 500), hard + rng.normal(0, 0.2, 500)
    r = paired_ratio([a], [b], resamples=3000, seed=1)
    ref = bootstrap((a, b), lambda x, y, axis=-1: x.mean(axis) / y.mean(axis), paired=True, vectorized=True,
                    n_resamples=3000, method="percentile", rng=np.random.default_rng(2)).confidence_interval
    assert abs(r.value - a.mean() / b.mean()) < 1e-12
    assert abs(r.low - ref.low) < 0.01 and abs(r.high - ref.high) < 0.01
    unpaired = paired_ratio([a], [rng.permutation(b)], resamples=3000, seed=1)  # same means, pairs broken
    assert (r.high - r.low) < 0.5 * (unpaired.high - unpaired.low)


def test_ratios_apart_for_frames_with_a_hidden_keypoint_are_those_of_each_subset() -> None:
    """seq halves para's error where every keypoint is in view and gains nothing where one is hidden:
    each row's ratio is the subset's own mean ratio over the seeds, the frame counts are the masks'."""
    base = _frames(1.0)
    in_view = np.arange(len(base)) < 300
    errs = {seed: {"baseline": 6.0 * base, "para": 5.0 * base * (1 + 0.1 * seed),
                   "seq": np.where(in_view, 0.5, 1.0) * 5.0 * base * (1 + 0.1 * seed)} for seed in (0, 1)}
    rows = [r for r in view_section(errs, in_view) if r.startswith("| every") or r.startswith("| a keypoint")]
    assert len(rows) == 2
    for row, mask, gain in zip(rows, (in_view, ~in_view), (0.5, 1.0), strict=True):
        cells = [c.strip() for c in row.strip("|").split("|")]
        para = np.mean([errs[s]["para"][mask].mean() for s in errs])
        assert int(cells[1]) == mask.sum() and abs(float(cells[3]) - para) < 0.005
        assert cells[5].startswith(f"{gain:.3f} ")  # seq / para of that subset alone
        want = np.mean([errs[s]["para"][mask] for s in errs], 0).mean() / (6.0 * base[mask]).mean()
        assert cells[6].startswith(f"{want:.3f} ")
    assert view_section(errs, in_view[:-1]) == [] and view_section(errs, None) == []


def test_writing_the_tables_again_keeps_the_full_frame_section(tmp_path: Path) -> None:
    """make paper-table rewrites RESULTS.md; bench.fullframe's section between its markers survives, byte for byte."""
    import argparse

    from bench.fullframe import BEGIN, END, update_results
    from bench.paper_table import write_results

    out = tmp_path / "RESULTS.md"
    section = f"{BEGIN}\n## Full frames and tracking\n\n| mouse | 93.0% |\n{END}"
    args = argparse.Namespace(preset="fast", size="table", data=None, results=str(tmp_path / "results"))
    write_results(out, args, [], {}, tmp_path / "runs", "today", "abc")
    update_results(out, section)
    write_results(out, args, [], {}, tmp_path / "runs", "tomorrow", "def")
    text = out.read_text()
    assert text.count(BEGIN) == 1 and section in text and "at commit `def`" in text


def test_rollin_ablation_of_a_run_not_on_this_machine_is_what_its_steps_printed(tmp_path: Path) -> None:
    from bench.paper_table import Step, rollin_ablation

    runs = tmp_path / "runs"
    seq0 = {"para_val_mean_mm": 10.3, "rollin_ablation": {"val_mean_mm": {"learned": 10.0, "reference": 10.1, "dagger": 10.05}}}
    (runs / "mouse" / "seq-fast").mkdir(parents=True)
    (runs / "mouse" / "seq-fast" / "metrics.json").write_text(json.dumps(seq0))
    seq1 = {"val_mean_mm": 9.9, "rollin_ablation": {"steps_per_stage": 9, "val_mean_mm": {"learned": 10.8, "reference": 10.9, "dagger": 10.85}}}
    done = {"mouse: train seq (seed 1)": Step("mouse: train seq (seed 1)", [], log=["noise", f"runs/seed-1/mouse/seq-fast: {json.dumps(seq1)}"]),
            "mouse: train para (seed 1)": Step("mouse: train para (seed 1)", [], log=['runs/seed-1/mouse/para-fast: {"val_mean_mm": 11.1}']),
            "mouse: train seq (seed 2)": Step("mouse: train seq (seed 2)", [], log=["killed before its metrics"])}
    got = rollin_ablation("mouse", runs, "fast", done)
    assert got == {0: {"para": 10.3, "learned": 10.0, "reference": 10.1, "dagger": 10.05},
                   1: {"para": 11.1, "learned": 10.8, "reference": 10.9, "dagger": 10.85}}


def _save_many(results: Path, prefix: str, n: int) -> None:
    from bench.paper_table import Step, save_step

    for i in range(n):
        save_step(results, Step(f"{prefix}: step {i}", ["python", str(i)], seconds=float(i)))


def test_steps_of_invocations_side_by_side_are_all_kept(tmp_path: Path) -> None:
    """Each invocation used to write back the record it read at its start, so the last one won; two that save steps
    (one after the other's start, then both at once in two processes) keep every step, with its own fields."""
    import multiprocessing as mp

    from bench.paper_table import Step, load_done, save_step

    save_step(tmp_path, Step("mouse: synth", ["a"], seconds=3.0))
    stale = load_done(tmp_path)  # what a second invocation read when it started
    save_step(tmp_path, Step("fish: synth", ["b"], seconds=4.0))
    stale["mouse: para"] = Step("mouse: para", ["c"])
    save_step(tmp_path, stale["mouse: para"])
    assert sorted(load_done(tmp_path)) == ["fish: synth", "mouse: para", "mouse: synth"]
    assert load_done(tmp_path)["fish: synth"].seconds == 4.0
    procs = [mp.get_context("spawn").Process(target=_save_many, args=(tmp_path, p, 25)) for p in ("hand", "dog")]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    done = load_done(tmp_path)
    assert len(done) == 3 + 50 and done["dog: step 24"].argv == ["python", "24"]
    assert json.loads((tmp_path / "steps.json").read_text())[0]["name"] == "mouse: synth"  # the file's order is kept
