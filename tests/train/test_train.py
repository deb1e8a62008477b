"""Training: the FK layer, each method's defining property, exact resume, DDP gradients."""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

import skeletons
from skeletons.lie import exp
from train.config import resolve
from train.data import augment, prepare
from train.loop import train
from train.methods import build
from train.models import Para, Seq, about, canonical_home, local_motion, patch_grid
from train.run import load_model, run_dir


def _cfg(root: Path, runs: Path, method: str = "para", *extra: str):
    return resolve("mouse", method, "tiny", [f"data={root}", f"runs={runs}", *extra])


@pytest.fixture(scope="module")
def prepared(tiny_data: Path):
    cfg = _cfg(tiny_data, Path("unused"))
    skel = skeletons.load("mouse")
    return prepare(tiny_data / "mouse" / "train", skel, cfg), prepare(tiny_data / "mouse" / "val", skel, cfg)


def test_prepared_cache_returns_the_uncached_tensors(tiny_data: Path) -> None:
    skel, folder = skeletons.load("mouse"), tiny_data / "mouse" / "val"
    cfg = _cfg(tiny_data, Path("unused"))
    fresh = prepare(folder, skel, cfg, cache=False)
    prepare(folder, skel, cfg)  # writes the cache (or finds it)
    cached = prepare(folder, skel, cfg)
    for a, b in ((fresh.images, cached.images), (fresh.joints, cached.joints), (fresh.centers, cached.centers)):
        assert torch.equal(a, b)
    other = prepare(folder, skel, dataclasses.replace(cfg, input_px=cfg.input_px * 2))  # another key, not the stale file
    assert other.images.shape[-1] == 2 * cfg.input_px
    assert len(list((folder / "cache").glob("prepared-*.safetensors"))) >= 2


def test_fk_layer_equals_skeleton_fk() -> None:
    skel = skeletons.load("hand")
    para = Para(resolve("hand", "para", "tiny"), skel, 300.0)
    xi = 0.2 * torch.randn(3, skel.num_keypoints, 6)
    with torch.no_grad():
        para.head.bias.copy_(xi[0].flatten())
    para.home, para.scale, para.pivot = skel.home.float(), torch.ones(1), torch.zeros(skel.num_keypoints, 3)
    # the layer on the skeleton's own home pose, twists about the origin ...
    out = para(torch.zeros(1, 1, 32, 32))
    assert torch.allclose(out[0], skel.fk(xi[0].double()).float(), atol=1e-6)  # ... is skeletons' fk


def test_para_starts_at_the_home_pose(prepared) -> None:
    train_set, _ = prepared
    model = build(_cfg(Path("d"), Path("r")), skeletons.load("mouse"), train_set.cube_mm)
    out = model(train_set.images[:4])
    assert torch.allclose(out, canonical_home(skeletons.load("mouse"), train_set.cube_mm).expand(4, -1, -1))


def test_para_learns_far_below_the_mean_pose(prepared, tmp_path: Path) -> None:
    train_set, val_set = prepared
    mean_pose = train_set.joints.mean(0)
    mean_err = float(((val_set.joints - mean_pose).norm(dim=-1).mean(-1) * val_set.cube_mm / 2).mean())
    cfg = _cfg(Path("d"), tmp_path, "para", "steps=400", "eval_every=400")
    metrics = train(cfg, progress=False, data=prepared)
    assert metrics["val_mean_mm"] < 0.6 * mean_err, (metrics["val_mean_mm"], mean_err)


def test_seq_stage_moves_only_its_subtree() -> None:
    skel = skeletons.load("hand")
    cfg = resolve("hand", "seq", "tiny")
    model = Seq(cfg, skel, 300.0, Para(cfg, skel, 300.0))
    torch.manual_seed(0)
    for p in model.stages.parameters():
        torch.nn.init.normal_(p, std=0.3)
    image = torch.rand(2, 1, cfg.model_px, cfg.model_px) * 2 - 1
    center = torch.tensor([[10.0, -20.0, 600.0], [0.0, 5.0, 700.0]])
    local = model.initial(image)
    t = skel.keypoints.index("middle_pip")
    moved = (model.keypoints(model.step(image, center, local, t)) - model.keypoints(local)).norm(dim=-1) > 1e-6
    assert moved.any(0).nonzero().flatten().tolist() == model.tree.subtree(t)


def test_patch_grid_centres_on_the_projection() -> None:
    """The patch of a normalised point is centred where the pinhole camera sees it."""
    center = torch.tensor([[30.0, -40.0, 650.0]])
    point = torch.tensor([[0.3, -0.2, 0.25]])
    grid = patch_grid(point, center, 200.0, 0.5, 9)
    mid = grid[0, 4, 4]
    x = center[0] + 100.0 * point[0]
    expect_u = (x[0] / x[2] - center[0, 0] / center[0, 2]) * center[0, 2] / 100.0
    expect_v = (x[1] / x[2] - center[0, 1] / center[0, 2]) * center[0, 2] / 100.0
    assert torch.allclose(mid, torch.stack([expect_u, expect_v]), atol=1e-5)


def test_deep_prior_bottleneck_is_pca_at_init(prepared) -> None:
    train_set, _ = prepared
    model = build(_cfg(Path("d"), Path("r"), "deepprior", "pca_k=8"), skeletons.load("mouse"), train_set.cube_mm)
    model.init_pca(train_set.joints)
    x = train_set.joints.reshape(len(train_set), -1).double().numpy()
    mean = x.mean(0)
    _, _, vt = np.linalg.svd(x - mean, full_matrices=False)  # numpy's PCA as the oracle
    coeffs = (x - mean) @ vt[:8].T
    recon = mean + coeffs @ vt[:8]
    signs = np.sign((vt[:8] * model.prior.weight.detach().double().numpy().T).sum(1))  # components' signs are free
    with torch.no_grad():
        out = model.prior(torch.tensor(coeffs * signs, dtype=torch.float32)).double().numpy()
    assert np.abs(out - recon).max() < 1e-4


def test_deep_prior_always_has_a_bottleneck() -> None:
    from train.models import DeepPrior

    cfg = resolve("mouse", "deepprior", "tiny", ["pca_k=30"])
    model = DeepPrior(cfg, skeletons.load("mouse"), 150.0)
    assert model.prior.in_features == 14 < 3 * 5  # 30 asked, 3T = 15 coordinates: one fewer


def test_augmentation_keeps_labels_on_the_image() -> None:
    """A bright dot at a keypoint's position moves with the keypoint."""
    img = torch.ones(1, 1, 64, 64)
    joints = torch.tensor([[[0.4, -0.3, 0.0]]])
    u, v = ((joints[0, 0, :2] + 1) * 32 - 0.5).round().long().tolist()
    img[0, 0, v - 1 : v + 2, u - 1 : u + 2] = -1
    from train.config import Augment

    out, moved = augment(img, joints, Augment(rotate=40, scale=0.15, shift=0.1), torch.Generator().manual_seed(3))
    vv, uu = torch.nonzero(out[0, 0] < 0, as_tuple=True)
    centre = torch.stack([uu.float().mean(), vv.float().mean()])
    assert torch.allclose((centre + 0.5) / 32 - 1, moved[0, 0, :2], atol=0.04)


def _weights(folder: Path) -> dict[str, torch.Tensor]:
    return load_file(str(folder / "weights.safetensors"))


def test_resume_is_exact(prepared, tmp_path: Path) -> None:
    full = _cfg(Path("d"), tmp_path / "a", "para", "steps=40", "eval_every=15")
    train(full, progress=False, data=prepared)
    part = dataclasses.replace(full, runs=str(tmp_path / "b"))
    train(part, stop_after=17, progress=False, data=prepared)
    assert json.loads((run_dir(part) / "config.json").read_text())["steps"] == 40
    train(part, progress=False, data=prepared)
    a, b = _weights(run_dir(full)), _weights(run_dir(part))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_run_rebuilds_from_its_own_config(prepared, tmp_path: Path) -> None:
    cfg = _cfg(Path("d"), tmp_path, "baseline", "steps=5")
    train(cfg, progress=False, data=prepared)
    loaded_cfg, skel, model, cube = load_model(run_dir(cfg))
    assert loaded_cfg == cfg and cube == prepared[0].cube_mm
    assert model(prepared[1].images[:2]).shape == (2, skel.num_keypoints, 3)


def _free_port() -> int:
    """A port no process listens on now, so two runs of the suite on one machine do not meet."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank: int, port: int, images, joints, out_dir: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE="2")
    torch.distributed.init_process_group("gloo", rank=rank, world_size=2)
    torch.manual_seed(0)
    model = Para(resolve("mouse", "para", "tiny"), skeletons.load("mouse"), 150.0)
    torch.nn.init.normal_(model.head.weight, std=0.01)
    ddp = torch.nn.parallel.DistributedDataParallel(model)
    from train.models import keypoint_loss

    keypoint_loss(ddp(images[rank::2]), joints[rank::2]).backward()
    if rank == 0:
        torch.save({k: p.grad for k, p in model.named_parameters()}, os.path.join(out_dir, "ddp.pt"))
    del ddp  # as train.loop.end_distributed: release DDP, wait for both ranks, then end the group
    torch.distributed.barrier()
    torch.distributed.destroy_process_group()


def test_ddp_gradient_equals_single_process(prepared, tmp_path: Path) -> None:
    train_set, _ = prepared
    images, joints = train_set.images[:16], train_set.joints[:16]
    port = _free_port()
    torch.multiprocessing.spawn(_ddp_worker, args=(port, images, joints, str(tmp_path)), nprocs=2, join=True)
    torch.manual_seed(0)
    model = Para(resolve("mouse", "para", "tiny"), skeletons.load("mouse"), 150.0)
    torch.nn.init.normal_(model.head.weight, std=0.01)
    from train.models import keypoint_loss

    keypoint_loss(model(images), joints).backward()
    ddp = torch.load(tmp_path / "ddp.pt", weights_only=True)
    for name, p in model.named_parameters():
        assert torch.allclose(p.grad, ddp[name], atol=1e-6, rtol=1e-4), name


def test_torchrun_trains_tiny_preset(tiny_data: Path, tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", str(_free_port()),
           "-m", "train", "--object", "mouse", "--method", "para", "--preset", "tiny", "--quiet",
           f"data={tiny_data}", f"runs={tmp_path}", "steps=4", "eval_every=4"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads((tmp_path / "mouse" / "para-tiny" / "metrics.json").read_text())
    assert metrics["steps"] == 4 and np.isfinite(metrics["val_mean_mm"])


@pytest.mark.parametrize("sweeps", [1, 2])
def test_seq_forward_equals_its_steps_in_order(sweeps: int) -> None:
    skel = skeletons.load("hand")
    cfg = resolve("hand", "seq", "tiny", [f"seq.sweeps={sweeps}"])
    model = Seq(cfg, skel, 300.0, Para(cfg, skel, 300.0))
    assert len(model.stages) == sweeps * skel.num_keypoints
    torch.manual_seed(1)
    for p in model.parameters():
        torch.nn.init.normal_(p, std=0.2)
    image = torch.rand(2, 1, cfg.model_px, cfg.model_px) * 2 - 1  # seq's fine crop
    center = torch.tensor([[10.0, -20.0, 600.0], [0.0, 5.0, 700.0]])
    with torch.no_grad():
        local = model.initial(image)
        for k in range(len(model.stages)):
            local = model.step(image, center, local, k)
            if k == skel.num_keypoints + 2:  # part of the second sweep
                assert torch.allclose(model(image, center, upto=k + 1), model.keypoints(local), atol=1e-5)
        assert torch.allclose(model(image, center), model.keypoints(local), atol=1e-5)
        assert torch.allclose(model(image, center, upto=0), model.para(model.para_view(image)), atol=1e-6)


@pytest.mark.parametrize("sweeps", [1, 2])
def test_seq_never_leaves_validation_worse_than_para(tiny_data: Path, tmp_path: Path, sweeps: int) -> None:
    from train.seq import train_seq

    cfg = _cfg(tiny_data, tmp_path, "seq", "steps=200", "eval_every=200", "seq.steps=60", "lr=0.01",  # a high lr: stages that overshoot
               f"seq.sweeps={sweeps}")
    skel = skeletons.load("mouse")
    fine = prepare(tiny_data / "mouse" / "train", skel, cfg), prepare(tiny_data / "mouse" / "val", skel, cfg)  # seq's fine crops
    m = train_seq(cfg, progress=False, data=fine)
    curve = [m["para_val_mean_mm"], *m["val_mean_mm_after_stage"]]
    assert len(curve) == 1 + sweeps * skel.num_keypoints
    assert all(b <= a for a, b in zip(curve, curve[1:], strict=False)), curve
    assert m["val_mean_mm"] <= m["para_val_mean_mm"] + 1e-6


def test_seq_refuses_a_para_run_of_another_network(prepared, tmp_path: Path) -> None:
    """seq rebuilds para from its own config: a para run trained with other twist scales would be
    misread silently, so it is an error naming the run's config.json and the field."""
    from train.run import RunError
    from train.seq import train_seq

    train(_cfg(Path("d"), tmp_path, "para", "steps=2", "twist_scale=0.1"), progress=False, data=prepared)
    with pytest.raises(RunError, match=r"para-tiny/config.json: twist_scale is 0.1, seq's config has 1.0"):
        train_seq(_cfg(Path("d"), tmp_path, "seq", "twist_scale=1.0"), progress=False, data=prepared)


def test_local_motion_moves_the_frame_by_the_outer_motion_about_its_pivot() -> None:
    from scipy.linalg import expm

    from skeletons.lie import hat

    torch.manual_seed(5)
    g = exp(torch.randn(8, 6, dtype=torch.float64))
    eta, pivot = 0.7 * torch.randn(8, 6, dtype=torch.float64), torch.randn(8, 3, dtype=torch.float64)
    lhs = g @ exp(local_motion(g, eta, pivot))
    rhs = torch.stack([torch.from_numpy(expm(hat(x).numpy())) for x in about(eta, pivot)]) @ g  # e^xi g, by scipy
    assert torch.allclose(lhs, rhs, atol=1e-10)
    turn = torch.cat([eta[:, :3], torch.zeros(8, 3, dtype=torch.float64)], -1)  # a pure turn about the pivot leaves it where it was
    moved = g @ exp(local_motion(g, turn, pivot)) @ torch.linalg.inv(g)
    assert torch.allclose((moved[:, :3, :3] @ pivot[..., None])[..., 0] + moved[:, :3, 3], pivot, atol=1e-10)
