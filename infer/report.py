"""The evaluation report as Markdown: one keypoint set per table, FPS named for what it includes,
full-frame errors beside their found rate."""

from __future__ import annotations

from typing import Any

from train.methods import METHODS, NAMES


def _full(ff: dict[str, Any]) -> str:
    """Mean over found frames beside the found rate (and empty frames reported), then the same with each frame's
    empty view as background where the split has one."""
    if not ff or ff.get("mean_mm_found") is None:
        return "-"
    empty = f", {ff['false_positives']}/{ff['frames_without_object']} empty frames reported" if ff.get("frames_without_object") else ""
    bg = ff.get("with_background")
    return f"{ff['mean_mm_found']:.1f} ({100 * ff['found_rate']:.1f}% found{empty})" + (f"; with its empty view {_full(bg)}" if bg else "")


def table(results: dict[str, Any], subset: str) -> list[str]:
    """Rows of the main table, on keypoint set ``subset`` (results["methods"][m]["sets"][subset])."""
    chain = has_swaps(results["methods"])
    head = ("| method | mean (mm) | median (mm) | worst frame (mm) | "
            + ("head and tail swapped: frames (share of the error) | " if chain else "")
            + "full frames: mean over found (found rate) | network FPS b=1 | network FPS b=64 | pipeline FPS b=1 |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for m in NAMES:
        r = results["methods"].get(m)
        if r is None:
            continue
        s, ff = r["sets"][subset], r.get("full_frames", {})
        pipe = ff.get("pipeline_fps_batch1")
        lines.append(f"| {METHODS[m].label} | {s['mean_mm']:.2f} | {s['median_mm']:.2f} | {s['worst_mm']:.1f} | "
                     + (f"{swaps_cell(r.get('swapped'))} | " if chain else "")
                     + f"{_full(ff)} | {network_fps_cells(r)} | {'-' if pipe is None else f'{pipe:.0f}'} |")
    return lines


def network_fps_cells(r: dict[str, Any]) -> str:
    """A method's network FPS at batch 1 and 64 as two table cells, marked where torch ran it (its ONNX export
    failed or did not match); results saved before ``runs_on`` was recorded are taken as ONNX Runtime's."""
    mark = "" if r.get("runs_on", "onnxruntime") == "onnxruntime" else " (torch)"
    return f"{r['fps_batch1']:.0f}{mark} | {r['fps_batch64']:.0f}{mark}"


def has_swaps(methods: dict[str, dict[str, Any]]) -> bool:
    """Whether the results carry head-and-tail swap figures (a chain skeleton's): the column shows."""
    return any(r.get("swapped") for r in methods.values())


def swaps_cell(sw: dict[str, float] | None) -> str:
    """Frames with head and tail swapped and their share of the error sum, as "4.8% (21% of the error)"."""
    return "-" if not sw else f"{100 * sw['frames']:.1f}% ({100 * sw['error_share']:.0f}% of the error)"


def markdown(results: dict[str, Any], sets: dict[str, str], has_seq: bool) -> str:
    """report.md of one object: a table per keypoint set (``sets``: name -> title), then the figures."""
    obj, n = results["object"], results["test_frames"]
    md = [f"# {obj}: synthetic test split ({n} frames, preset {results['preset']})", "",
          "Mean keypoint error in mm over the table's keypoints and all frames (the paper's metric), median and worst frame. "
          "Network FPS: the network alone on prepared crops, batch 1 and 64, on this machine. Full frames: the test_full "
          "split through detection; the mean is over the frames where the object was found, beside the found rate, without a "
          "background and, where the split stores each frame's empty view, with it as background. "
          "Pipeline FPS: detection, crops and network on full frames at batch 1, without a background.", ""]
    for key, title in sets.items():
        md += [f"## {title}", "", *table(results, key), ""]
    resets = {m: r for m, r in results["methods"].items() if r.get("stages_reset") is not None}
    for m, r in resets.items():  # results written before "stages" existed: one sweep, a stage per keypoint
        reset = r["stages_reset"]
        md += [f"{METHODS[m].label}: {len(reset)} of {r.get('stages') or results['num_keypoints']} stages reset to the identity by validation"
               + (f" (stages {', '.join(map(str, reset))})." if reset else "."), ""]
    md += [f"![largest error](cdf_max.png) ![mean error](cdf_mean.png) (x-axis to {results['curve_range_mm']:.0f} mm)", "",
           "![per keypoint](per_keypoint.png)", "",
           "Overlays: ground truth black, baseline blue, para red, seq green.", "", "![gallery](gallery.png)", "",
           "Worst frames per method:", "", "![worst](worst.png)", ""]
    if has_seq:
        md += ["seq's keypoint-by-keypoint refinement of one frame:", "", "![seq](seq_refinement.png)", ""]
    return "\n".join(md)
