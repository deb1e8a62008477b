"""infer.runtime: ONNX Runtime gives torch's outputs at every batch size from one export, and a
network the exporter cannot take falls back to torch with one warning and the same outputs."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest
import torch
from torch import nn

from infer import runtime
from infer.runtime import Compiled, agrees, onnx_bytes


class _Net(nn.Module):
    def __init__(self):
        super().__init__()
        torch.manual_seed(0)
        self.conv, self.bn, self.fc = nn.Conv2d(1, 8, 3, 2, 1), nn.BatchNorm2d(8), nn.Linear(8, 3)
        self.bn.running_mean.normal_(), self.bn.running_var.uniform_(0.5, 2)

    def forward(self, x: torch.Tensor, unused: torch.Tensor) -> torch.Tensor:
        return self.fc(torch.relu(self.bn(self.conv(x))).mean((2, 3)))


def test_one_export_serves_every_batch_size_with_torch_s_outputs(monkeypatch):
    exports = []
    monkeypatch.setattr(runtime, "onnx_bytes", lambda m, ex: exports.append(1) or onnx_bytes(m, ex))
    net = _Net().eval()
    run = Compiled(net, "onnxruntime")
    for b in (1, 7, 2):
        x, c = torch.rand(b, 1, 16, 16), torch.rand(b, 3)
        with torch.no_grad():
            want = net(x, c)
        np.testing.assert_allclose(run(x, c).numpy(), want.numpy(), atol=1e-5)
    assert len(exports) == 1 and len(run.sessions) == 2 and not run.graphs and not run.fell_back  # batch 1, and the others
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1 if threads > 1 else 2)  # a session is made for a thread count
        run(torch.rand(1, 1, 16, 16), torch.rand(1, 3))
    finally:
        torch.set_num_threads(threads)
    assert len(run.sessions) == 3
    for sess, _ in run.sessions.values():  # threads sleep between runs: a spinning pool halved the single-frame pipeline
        opts = sess.get_session_options()
        assert opts.get_session_config_entry("session.intra_op.allow_spinning") == "0"
        assert opts.get_session_config_entry("session.inter_op.allow_spinning") == "0"


def _failing_export(module, examples):
    raise RuntimeError("Exporting the operator 'aten::opaque' to ONNX opset version 17 is not supported.")


def _other_weights(module, examples):
    other = _Net().eval()
    with torch.no_grad():
        other.fc.bias.add_(1.0)
    return onnx_bytes(other, examples)


@pytest.mark.parametrize("export, why", [(_failing_export, "ONNX export failed .*aten::opaque"),
                                         (_other_weights, "ONNX Runtime differs from torch by 1")])
def test_a_network_onnx_runtime_cannot_run_as_torch_does_runs_in_torch_after_one_warning(monkeypatch, export, why):
    net = _Net().eval()
    monkeypatch.setattr(runtime, "onnx_bytes", export)
    run = Compiled(net, "onnxruntime", "the net")
    x, c = torch.rand(3, 1, 16, 16), torch.rand(3, 3)
    with pytest.warns(RuntimeWarning, match=f"the net: {why}.*running it in torch"):
        got = run(x, c)
    with torch.no_grad():
        np.testing.assert_allclose(got.numpy(), net(x, c).numpy(), atol=1e-6)
    assert run.fell_back and not run.sessions and len(run.graphs) == 1
    assert run.runs_on.startswith("torch (") and Compiled(net, "onnxruntime").runs_on == "onnxruntime"
    with warnings.catch_warnings(record=True) as later:
        warnings.simplefilter("always")
        run(x, c)
    assert not later and len(run.graphs) == 1  # one warning, one graph


def test_an_export_a_pixel_off_on_its_example_is_kept_when_it_agrees_on_the_nudged_example(monkeypatch):
    """A check that fails on the export example alone (as a seq patch a pixel off does) is made once more on the
    example scaled by 1 + NUDGE; an export kept so runs in ONNX Runtime, one that fails both falls back."""
    calls = []

    def first_fails(got, ref):
        calls.append(got.shape)
        return len(calls) > 1

    monkeypatch.setattr(runtime, "agrees", first_fails)
    run = Compiled(_Net().eval(), "onnxruntime", "the net")
    run(torch.rand(1, 1, 16, 16), torch.rand(1, 3))
    assert len(calls) == 2 and not run.fell_back and len(run.sessions) == 1 and run.runs_on == "onnxruntime"
    monkeypatch.setattr(runtime, "agrees", lambda got, ref: False)
    again = Compiled(_Net().eval(), "onnxruntime", "the net")
    with pytest.warns(RuntimeWarning, match="running it in torch"):
        again(torch.rand(1, 1, 16, 16), torch.rand(1, 3))
    assert again.fell_back and not again.sessions


class _Sleeps:
    def __init__(self, seconds: float):
        self.seconds, self.runs = seconds, 0

    def run(self, outputs, feed):
        self.runs += 1
        time.sleep(self.seconds)


def test_the_faster_of_two_sessions_is_kept_and_timing_stays_within_its_budget():
    slow, quick = _Sleeps(0.004), _Sleeps(0.001)
    assert runtime.faster((slow, ["in0"]), (quick, ["in0"]), {})[0] is quick
    assert runtime.faster((quick, ["in0"]), (slow, ["in0"]), {})[0] is quick
    a, b = _Sleeps(0.05), _Sleeps(0.06)
    runtime.faster((a, []), (b, []), {}, budget_s=0.2)
    assert a.runs == b.runs == 2  # two rounds reach the budget: no more


def test_an_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend 'tensorrt': expected one of"):
        Compiled(_Net(), "tensorrt")


def test_an_export_is_kept_and_read_back_and_a_stale_one_is_made_again(tmp_path, monkeypatch):
    """A second run reads the cached export (the exporter is not called again) and gives torch's outputs;
    an export of other weights in the cache fails the check against torch and is exported again, unwarned."""
    net = _Net().eval()
    x, c = torch.rand(2, 1, 16, 16), torch.rand(2, 3)
    Compiled(net, "onnxruntime", cache=tmp_path)(x, c)
    kept = tmp_path / "1x16x16_3.onnx"
    assert kept.is_file() and not list(tmp_path.glob("*.tmp*"))  # no temporary file left (train.run.atomic_write's name)
    monkeypatch.setattr(runtime, "onnx_bytes", _failing_export)
    again = Compiled(net, "onnxruntime", cache=tmp_path)
    with torch.no_grad():
        np.testing.assert_allclose(again(x, c).numpy(), net(x, c).numpy(), atol=1e-5)
    assert not again.fell_back and len(again.sessions) == 1
    monkeypatch.undo()
    kept.write_bytes(_other_weights(net, (x, c)))  # retrained weights meeting an old export
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fresh = Compiled(net, "onnxruntime", cache=tmp_path)
        with torch.no_grad():
            np.testing.assert_allclose(fresh(x, c).numpy(), net(x, c).numpy(), atol=1e-5)
    assert not fresh.fell_back and kept.read_bytes() == onnx_bytes(net, (x, c))


def test_an_export_agrees_despite_one_output_a_pixel_off_but_not_when_it_computes_something_else():
    """seq samples its patches nearest-neighbour: one stage's output may move with a float rounding upstream."""
    ref = np.random.default_rng(0).uniform(-1, 1, (1, 21, 3)).astype(np.float32)
    one_off = ref.copy()
    one_off[0, 5:15] += 7e-4  # a stage's subtree moved (the fish's seq once: 7e-4 cube units, 0.05 mm), at batch 1
    assert agrees(ref + 1e-6, ref) and agrees(one_off, ref)
    assert not agrees(ref + 3e-3, ref)  # every output off: another computation
    assert not agrees(ref + np.where(np.arange(21) == 3, 0.5, 0)[None, :, None], ref)  # one keypoint far off
    assert not agrees(ref[:, :20], ref)


def test_a_batch_export_agrees_with_a_few_samples_a_pixel_off_but_not_with_many_or_one_far():
    """On 256 test crops a fish seq export moved 0-3 samples' subtrees by up to 0.02 cube units (a patch a pixel
    off) and the rest by 5e-7; that must agree, a batch-1 example so off must not, nor many samples or one far off."""
    rng = np.random.default_rng(1)
    ref = rng.uniform(-1, 1, (256, 21, 3)).astype(np.float32)
    few = ref + rng.normal(0, 5e-7, ref.shape).astype(np.float32)
    few[[3, 90, 200], 5:] += 0.02
    assert agrees(few, ref)
    assert not agrees(few[3:4], ref[3:4])  # the same sample alone
    many = ref.copy()
    many[:40, 5:] += 0.02
    assert not agrees(many, ref)
    far = ref.copy()
    far[7, 12] += 0.5
    assert not agrees(far, ref)


@pytest.mark.parametrize("para", ["root_rotation=6d", "para_root=centre"])
def test_a_seq_of_two_sweeps_on_a_6d_root_or_centre_rooted_para_runs_in_onnx_runtime_as_in_torch(para: str):
    """The options that change the network's graph (seq.sweeps, root_rotation, para_root) export without falling back."""
    import skeletons
    from train.config import resolve
    from train.models import Para, Seq

    cfg = resolve("mouse", "seq", "tiny", ["seq.sweeps=2", para])
    skel = skeletons.load("mouse")
    torch.manual_seed(2)
    model = Seq(cfg, skel, 150.0, Para(cfg, skel, 150.0))
    for p in model.parameters():
        nn.init.normal_(p, std=0.1)
    x = torch.rand(3, 1, cfg.model_px, cfg.model_px) * 2 - 1
    c = torch.tensor([[5.0, -8.0, 700.0], [0.0, 0.0, 650.0], [-12.0, 3.0, 800.0]])
    run = Compiled(model, "onnxruntime", "seq")
    got = run(x, c)
    assert not run.fell_back
    with torch.no_grad():
        np.testing.assert_allclose(got.numpy(), model(x, c).numpy(), atol=1e-4)


def test_a_run_keeps_only_the_exports_of_its_weights_and_code(tmp_path):
    """Exports made for other weights or by other code (other onnx_cache folders) go once a network of the run
    has its own; its own, a para pass's folder in it and folders the cache did not name stay."""
    net = _Net().eval()
    run = tmp_path / "run"
    run.mkdir()
    (run / runtime.WEIGHTS).write_bytes(b"weights")
    cache = runtime.onnx_cache(run)
    stale = [run / runtime.CACHE_DIR / name for name in ("7-1798-0123456789", f"{cache.name.split('-')[0]}-1-abcdef0123")]
    mine = run / runtime.CACHE_DIR / "notes"
    for folder in (*stale, mine):
        folder.mkdir(parents=True)
        (folder / "1x16x16_3.onnx").write_bytes(b"old")
    x, c = torch.rand(2, 1, 16, 16), torch.rand(2, 3)
    Compiled(net, "onnxruntime", cache=cache / "para-pass")(x, c)
    assert (cache / "para-pass" / "1x16x16_3.onnx").is_file()
    assert not any(p.exists() for p in stale) and (mine / "1x16x16_3.onnx").is_file()
    Compiled(net, "onnxruntime", cache=cache)(x, c)  # the run's other network, its export beside the para pass's
    assert sorted(p.name for p in cache.iterdir()) == ["1x16x16_3.onnx", "para-pass"]
