"""What a user checks by eye after tracking: an overlay MP4 (depth colour map, projected skeleton,
confidence, frame number) and a summary plot (track, speed, confidence, lost frames)."""

from __future__ import annotations

from pathlib import Path

import av
import cv2
import numpy as np

from infer.readers import Recording
from infer.session import read_session
from synth.camera import Intrinsics, project
from synth.preview import depth_to_colour, draw_skeleton

GREEN, RED, WHITE = (60, 220, 60), (40, 40, 230), (255, 255, 255)


def overlay_frame(depth: np.ndarray, k: Intrinsics, parents: list[int], keypoints: np.ndarray | None, frame: int,
                  confidence: float, center_mm: float, span_mm: float) -> np.ndarray:
    """One BGR frame (H, W, 3): depth over ``center_mm +- span_mm / 2``, the skeleton when found,
    the frame number and confidence (green), or 'lost' (red)."""
    img = depth_to_colour(depth, center_mm, span_mm)
    if keypoints is not None and np.isfinite(keypoints).all():
        draw_skeleton(img, project(k, keypoints.astype(np.float64)), parents, colour=WHITE)
        text, colour = f"{frame}  conf {confidence:.2f}", GREEN
    else:
        text, colour = f"{frame}  lost", RED
    cv2.putText(img, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, colour, 1, cv2.LINE_AA)
    return img


def write_overlay(rec: Recording, session: Path, out: Path, max_frames: int | None = 1800, fps: float = 30.0,
                  chunk: int = 64) -> Path:
    """The first ``max_frames`` frames (None: all) of ``rec`` with the session's keypoints, as an
    H.264 MP4 (written as .tmp and renamed)."""
    data, attrs = read_session(session)
    k = Intrinsics.from_array(np.asarray(attrs["intrinsics"]))
    parents = [int(p) for p in attrs["parents"]]
    cube = float(attrs["cube_mm"])
    n = len(rec) if max_frames is None else min(len(rec), max_frames)
    z = data["center"][data["found"], 2]
    mid = float(np.median(z)) + cube / 4 if len(z) else 1000.0  # the object near the hot end, its floor in the middle
    tmp = out.with_name(out.stem + ".tmp.mp4")
    h, w = rec.shape
    with av.open(str(tmp), "w") as c:
        st = c.add_stream("libx264", rate=round(fps), options={"crf": "20", "preset": "veryfast"})
        st.width, st.height, st.pix_fmt = w + w % 2, h + h % 2, "yuv420p"
        for s, frames in rec.chunks(0, chunk):
            for i, d in enumerate(frames[: max(0, n - s)]):
                t = s + i
                kp = data["keypoints"][t] if data["found"][t] else None
                img = overlay_frame(d, k, parents, kp, t, float(data["confidence"][t]), mid, 2 * cube)
                img = cv2.copyMakeBorder(img, 0, h % 2, 0, w % 2, cv2.BORDER_CONSTANT)
                c.mux(st.encode(av.VideoFrame.from_ndarray(img, format="bgr24")))
            if s + len(frames) >= n:
                break
        c.mux(st.encode())
    tmp.replace(out)
    return out


def write_summary(session: Path, out: Path) -> Path:
    """A PNG of the session: keypoint-centroid track (x, y mm; colour = time), speed (mm/s),
    confidence, and lost frames over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data, attrs = read_session(session)
    t, found = data["timestamp"], data["found"].astype(bool)
    c = data["keypoints"].mean(1)  # (N, 3) centroid, NaN where lost
    speed = np.linalg.norm(np.diff(c, axis=0), axis=1) / np.maximum(np.diff(t), 1e-9)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    sc = ax[0, 0].scatter(c[found, 0], c[found, 1], c=t[found], s=4, cmap="viridis")
    ax[0, 0].set(xlabel="x (mm)", ylabel="y (mm)", title=f"track: found {found.mean():.1%} of {len(found)} frames", aspect="equal")
    ax[0, 0].invert_yaxis()
    fig.colorbar(sc, ax=ax[0, 0], label="time (s)")
    ax[0, 1].plot(t[1:], speed, lw=0.8)
    ax[0, 1].set(xlabel="time (s)", ylabel="speed (mm/s)", title="speed of the keypoint centroid")
    ax[1, 0].plot(t, data["confidence"], lw=0.8)
    ax[1, 0].axhline(json_setting(attrs, "min_confidence", 0.5), color="r", ls="--", lw=0.8, label="threshold")
    ax[1, 0].set(xlabel="time (s)", ylabel="confidence", ylim=(-0.02, 1.02), title="confidence")
    ax[1, 0].legend(loc="lower right")
    ax[1, 1].fill_between(t, 0, (~found).astype(float), step="mid", color="r", alpha=0.6)
    ax[1, 1].set(xlabel="time (s)", yticks=[0, 1], yticklabels=["found", "lost"], title=f"lost frames: {int((~found).sum())}")
    fig.tight_layout()
    tmp = out.with_name(out.stem + ".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(out)
    return out


def json_setting(attrs: dict, key: str, default: float) -> float:
    """A value of the session's ``settings`` attribute (JSON), or ``default``."""
    import json

    try:
        return float(json.loads(attrs["settings"])[key])
    except (KeyError, TypeError, ValueError):
        return default
