"""A session HDF5 (:mod:`infer.session`) as NWB through ndx-pose, the format DeepLabCut and SLEAP
export to: one ``PoseEstimationSeries`` per keypoint (x, y, z in metres in the camera frame, NaN
where not found, the session's confidence), their ``Skeleton`` (nodes and the kinematic tree's
edges), in a ``behavior`` processing module. Optional: ``pip install -e .[nwb]``.
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path

import numpy as np

from infer.session import read_session

CONFIDENCE = "the tracker's confidence per frame (infer.track): how well the estimate is seen in the frame, in [0, 1]"


def write_nwb(session: Path, out: Path | None = None, keypoints: str = "keypoints") -> Path:
    """``session``'s ``keypoints`` (or ``keypoints_raw``) as ``out`` (default ``<session>.nwb``),
    written as ``.partial.nwb`` and renamed: an NWB file that exists is complete."""
    try:
        from ndx_pose import PoseEstimation, PoseEstimationSeries, Skeleton, Skeletons
        from pynwb import NWBHDF5IO, NWBFile
    except ImportError:
        raise RuntimeError("NWB export needs ndx-pose: pip install -e .[nwb] (or pip install ndx-pose)") from None
    data, attrs = read_session(session)
    names = [n.decode() if isinstance(n, bytes) else str(n) for n in attrs["keypoint_names"]]
    parents = [int(p) for p in attrs["parents"]]
    out = Path(out) if out is not None else session.with_suffix(".nwb")
    nwb = NWBFile(session_description=f"deep-l2s tracking of {attrs.get('recording', session.stem)}", identifier=session.stem,
                  session_start_time=datetime.datetime.fromtimestamp(session.stat().st_mtime, datetime.UTC))
    device = nwb.create_device(name="depth_camera", description=f"intrinsics fx, fy, cx, cy: {attrs.get('intrinsics')}")
    edges = np.array([[p, i] for i, p in enumerate(parents) if p >= 0], dtype=np.uint8).reshape(-1, 2)
    skeleton = Skeleton(name="skeleton", nodes=names, edges=edges)
    t = data["timestamp"].astype(np.float64)
    conf = data["confidence"].astype(np.float32)
    series: list = []
    for j, n in enumerate(names):  # one time base, stored once and linked from the other series
        series.append(PoseEstimationSeries(
            name=n, description=f"keypoint {n}", data=data[keypoints][:, j].astype(np.float64) / 1000.0, unit="meters",
            reference_frame="the depth camera's optical frame: x right, y down, z forward",
            timestamps=series[0] if series else t, confidence=conf, confidence_definition=CONFIDENCE))
    pose = PoseEstimation(name="PoseEstimation", pose_estimation_series=series, description=f"run {attrs.get('run')}",
                          scorer=str(attrs.get("run")), source_software="deep-l2s", skeleton=skeleton, device=device)
    behavior = nwb.create_processing_module(name="behavior", description="pose estimated by deep-l2s")
    behavior.add(Skeletons(skeletons=[skeleton]))
    behavior.add(pose)
    tmp = out.with_name(out.stem + ".partial.nwb")
    with NWBHDF5IO(str(tmp), mode="w") as io:
        io.write(nwb)
    os.replace(tmp, out)
    return out
