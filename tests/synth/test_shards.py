"""Split folders: same bytes whoever renders them, resume after kill -9, corruption named."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import skeletons
from synth.__main__ import main
from synth.generate import Job, generate
from synth.settings import settings_for
from synth.shards import DataError, Split, verify

SMALL = ["crop_px=32", "shard_size=20"]


def _job(out: Path, n: int = 60, extra: tuple[str, ...] = ()) -> Job:
    return Job("mouse", settings_for(skeletons.load("mouse"), [*SMALL, *extra]), "train", n, out, seed=3)


def _bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("shard-*.h5"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "train"
    generate(_job(out), workers=1, progress=False)
    return out


def test_same_bytes_from_one_and_two_workers(reference: Path, tmp_path: Path) -> None:
    generate(_job(tmp_path / "two"), workers=2, progress=False)
    assert _bytes(tmp_path / "two") == _bytes(reference) and len(_bytes(reference)) == 3


def test_resume_after_kill_mid_shard(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "synth", "--object", "mouse", "--split", "train", "--n", "60", "--out", str(out),
           "--workers", "1", "--seed", "3", "--quiet", *SMALL, "crop_px=32"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    while not (out / "shard-00000.json").exists() and time.time() < deadline:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert len(list(out.glob("shard-*.h5"))) < 3, "killed before the split was complete"
    assert verify(out), "an interrupted split reports what is missing"
    generate(_job(out), workers=1, progress=False)
    assert _bytes(out) == _bytes(reference)
    assert not list(out.glob("*.tmp*")) and verify(out) == []


def test_shard_ranges_fill_one_folder(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "ranges"
    generate(_job(out), workers=1, shards=(1, 3), progress=False)
    assert verify(out) == [f"{out / 'shard-00000.h5'}: missing"]
    generate(_job(out), workers=1, shards=(0, 1), progress=False)
    assert _bytes(out) == _bytes(reference) and verify(out) == []


def test_corrupted_and_truncated_shards_are_named(reference: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "bad"
    out.mkdir()
    for p in reference.iterdir():
        (out / p.name).write_bytes(p.read_bytes())
    data = bytearray((out / "shard-00001.h5").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (out / "shard-00001.h5").write_bytes(bytes(data))
    with pytest.raises(DataError, match=r"shard-00001\.h5: checksum differs"):
        Split(out)
    (out / "shard-00002.h5").write_bytes((reference / "shard-00002.h5").read_bytes()[:5000])
    with pytest.raises(DataError, match=r"shard-00001\.h5"):
        Split(out)
    assert main(["verify", str(out)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines == [f"{out / 'shard-00001.h5'}: checksum differs from the manifest",
                     f"{out / 'shard-00002.h5'}: unfinished or truncated (no matching record)"]


def test_manifest_guards_settings_and_skeleton(reference: Path, tmp_path: Path) -> None:
    expected = r"manifest\.json: made with other settings \(settings\.noise\.model: 'structured_light' stored vs 'none' now\)"
    with pytest.raises(DataError, match=expected):
        generate(_job(reference, extra=("noise.model=none",)), workers=1, progress=False)
    with pytest.raises(DataError, match="not the one it is read with"):
        Split(reference, skeleton_sha256=skeletons.load("fish").sha256())
    assert len(Split(reference, skeleton_sha256=skeletons.load("mouse").sha256())) == 60


def test_a_manifest_from_before_a_setting_existed_reads_as_its_default(reference: Path, tmp_path: Path) -> None:
    """A split rendered before ``frames.background`` existed resumes under today's code (the key's default is what the
    code of the day did) instead of being refused; asked for the new behaviour, it is refused, naming the key."""
    import json
    import shutil

    old = tmp_path / "train"
    shutil.copytree(reference, old)
    manifest = json.loads((old / "manifest.json").read_text())
    del manifest["settings"]["frames"]["background"]
    (old / "manifest.json").write_text(json.dumps(manifest))
    before = {p.name: p.stat().st_mtime_ns for p in old.glob("shard-*.h5")}
    generate(_job(old), workers=1, progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in old.glob("shard-*.h5")} == before  # resumed: nothing rendered again
    assert _bytes(old) == _bytes(reference)
    with pytest.raises(DataError, match=r"settings\.frames\.background: False stored vs True now"):
        generate(_job(old, extra=("frames.background=true",)), workers=1, progress=False)


def test_reader_random_access_matches_samples(reference: Path) -> None:
    split = Split(reference)
    idx = np.random.default_rng(0).permutation(len(split))[:25]
    batch = split.batch(idx)
    for j, i in enumerate(idx):
        one = split[int(i)]
        for key in ("depth", "keypoints", "visible", "intrinsics"):
            assert np.array_equal(batch[key][j], one[key])
    assert isinstance(split.arrays[0]["depth"], np.memmap)
    assert batch["depth"].shape == (25, 32, 32) and batch["depth"].dtype == np.uint16
    with pytest.raises(IndexError):
        split[60]


def test_custom_urdf_without_sidecar_renders_in_view(third_party: Path, tmp_path: Path) -> None:
    out = tmp_path / "toy"
    assert main(["render", str(third_party), "--n", "6", "--out", str(out), "--quiet", "crop_px=48"]) == 0
    split = Split(out)
    assert len(split) == 6 and (out / "preview.png").stat().st_size > 1000
    b = split.batch(range(6))
    assert ((b["uv"] >= 0) & (b["uv"] <= 47)).all()
    assert ((b["depth"] > 0).reshape(6, -1).mean(1) > 0.02).all()
    assert b["visible"].mean() > 0.3
