"""The trained networks at inference, run by ONNX Runtime: on a CPU it runs these small nets at
batch 1 1.5-2x (pose nets) to 3-7x (verifier, centre detector) faster than torch's traced graphs
(one thread each, same run, the fast preset's runs of mouse, fish and hand).

A :class:`Compiled` network is exported once per input shape (the batch left free, so one export
serves every batch size; batch 1 and larger batches each get a session, on one intra-op thread or all,
whichever runs the first such call faster: :func:`faster`), checked against torch on the example it was exported with, and run from
numpy. Where export fails or the check does not hold, it says so once and runs the torch graph
(traced and frozen) instead: the same outputs either way, to float rounding. With a ``cache``
folder the exported model is kept there (``<shape>.onnx``) and read back by later runs, which check
it against torch as they would a fresh export and export again when it fails: exporting seq's 21-23
stages takes 5-10 s, a first estimate with torch's tracing 2.
"""

from __future__ import annotations

import functools
import hashlib
import io
import re
import shutil
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import nn

from train.run import WEIGHTS, atomic_write

BACKENDS = ("onnxruntime", "torch")
# how near the export's outputs must be to torch's on the export example, relative to the outputs' scale:
# on the whole, and at worst (seq's patches are sampled nearest-neighbour, so a float rounding upstream
# can move a patch by a pixel and one stage's output with it: the fish's seq once differed by 7e-4 in one
# output, 0.05 mm; an export that computes something else differs everywhere, by far more)
TOLERANCE, WORST = 1e-3, 1e-2
# A batch's share of samples that may differ by more than WORST, and by how much at most. seq's patch a pixel
# off moves a stage's subtree: on 256 test crops, 0-3 samples by 0.002-0.023 (fish and mouse seq runs of the
# table), the others by 5e-7. That made 1 of the 3 fish seeds' evals run seq in torch (133 FPS at batch 1
# instead of about 190). Below 20 samples none may.
OUTLIERS, OUTLIER_WORST = 0.05, 0.1
# A batch-1 example a pixel off cannot be told from a wrong export by its numbers: the export is checked once
# more on the example scaled by 1 + NUDGE (sampling points move a hundredth of a pixel), and a wrong one fails both.
NUDGE = 1e-4
MAX_SHAPES = 12  # input shapes (without the batch) kept per network; others run eagerly in torch


def session_options(threads: int):
    """ONNX Runtime options for ``threads`` intra-op threads (as torch's), sequential across ops, and
    threads that sleep between runs instead of spinning: between two networks of a frame the
    estimator works in numpy, and a spinning pool took its cores. On 2 cores with 2 threads, the
    single-frame pipeline ran 2.0-2.3x faster without spinning (mouse seq 31 -> 63 FPS, hand 28 -> 57,
    same run). A network alone at batch 1 runs 5% slower in a tight loop (the mouse's seq, 1.42 -> 1.49
    ms); in ``infer eval``'s figures (one pose network, geometric detection) the difference is within
    this machine's noise: two evals each way, seq 505 and 544 FPS spinning against 534 and 462 not."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.add_session_config_entry("session.inter_op.allow_spinning", "0")
    opts.log_severity_level = 3  # warnings about unused initialisers are not the user's business
    return opts


def onnx_bytes(module: nn.Module, examples: Sequence[torch.Tensor]) -> bytes:
    """``module`` exported to ONNX (opset 17) with inputs ``in0, in1, ...`` and a free batch axis."""
    names = [f"in{i}" for i in range(len(examples))]
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer notices
        torch.onnx.export(module, tuple(examples), buf, input_names=names, output_names=["out"], opset_version=17,
                          dynamo=False, dynamic_axes={**{n: {0: "batch"} for n in names}, "out": {0: "batch"}})
    return buf.getvalue()


# the sources that define the exported graphs: an export made by other code is not read back, even where
# it would pass the check against torch (a rewrite with the same outputs and half the ops would go unused)
GRAPH_SOURCES = ("train/models.py", "train/levels.py", "train/nets.py", "train/detector.py", "train/verifier.py", "train/members.py",
                 "skeletons/lie.py", "skeletons/kinematics.py", "infer/estimator.py")


@functools.cache
def graph_code() -> str:
    """A short digest of :data:`GRAPH_SOURCES` as this checkout has them."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha1()
    for name in GRAPH_SOURCES:
        digest.update((root / name).read_bytes())
    return digest.hexdigest()[:10]


CACHE_DIR = "onnx"  # a run's exports: CACHE_DIR/<weights size>-<weights mtime ns>-<graph code>/
_CACHE_KEY = re.compile(r"\d+-\d+-[0-9a-f]{10}")


def onnx_cache(run: Path | None) -> Path | None:
    """Where a run's networks are kept exported (:mod:`infer.runtime`): ``<run>/onnx/``, per weights
    file (its size and time) and the code of the graphs (:func:`graph_code`), so neither retrained
    weights nor changed code meet an old export."""
    if run is None:
        return None
    weights = Path(run) / WEIGHTS
    if not weights.is_file():
        return None
    st = weights.stat()
    return Path(run) / CACHE_DIR / f"{st.st_size}-{st.st_mtime_ns}-{graph_code()}"


def prune_others(cache: Path) -> list[Path]:
    """Remove the exports beside ``cache`` (a run's :func:`onnx_cache` folder, or a folder in it) that were
    made for other weights or by other code, and return them: this code reads back only its own (a seq
    export is 20-25 MB, and each code change or retraining wrote one more: the bench's runs had kept 560 MB of
    them). Only folders named as :func:`onnx_cache` names them are touched; another checkout of other code
    sharing the run exports its own again (seq: 5-10 s)."""
    key = next((p for p in (cache, *cache.parents) if p.parent.name == CACHE_DIR and _CACHE_KEY.fullmatch(p.name)), None)
    if key is None:
        return []
    try:
        gone = [p for p in key.parent.iterdir() if p != key and p.is_dir() and _CACHE_KEY.fullmatch(p.name)]
    except OSError:  # no folder yet (a read-only run keeps none), or one we cannot list
        return []
    for p in gone:
        shutil.rmtree(p, ignore_errors=True)
    return gone


def agrees(got: np.ndarray, ref: np.ndarray) -> bool:
    """Whether outputs ``got`` (batch first) match torch's ``ref``, relative to the outputs' scale (at least 1):
    the same shape, the mean difference within :data:`TOLERANCE`, and every sample's largest within
    :data:`WORST` but for a share :data:`OUTLIERS` of the batch, which stay within :data:`OUTLIER_WORST`."""
    if got.shape != ref.shape:
        return False
    diff, scale = np.abs(got.astype(np.float64) - ref), max(1.0, float(np.abs(ref).max()))
    per_sample = diff.reshape(len(diff), -1).max(1) if diff.ndim > 1 else diff
    beyond = int((per_sample > WORST * scale).sum())
    return bool(diff.mean() <= TOLERANCE * scale and beyond <= int(OUTLIERS * len(per_sample))
                and per_sample.max() <= OUTLIER_WORST * scale)


def faster(a: tuple[object, list[str]], b: tuple[object, list[str]], feed: dict[str, np.ndarray],
           budget_s: float = 0.2) -> tuple[object, list[str]]:
    """Of two sessions of one model, the one that runs ``feed`` faster (median of up to 7 runs each,
    alternated, within about ``budget_s``). One intra-op thread against two: a seq network at batch 1 is
    thousands of small ops, and handing them to a pool costs more than it gains (the fish's seq, 2 cores:
    6.95 -> 4.7 ms a frame, its hand 6.91 -> 5.08); a full-frame heatmap gains from the second thread."""
    times: list[list[float]] = [[], []]
    for _ in range(7):
        for sess, t in zip((a[0], b[0]), times, strict=True):
            t0 = time.perf_counter()
            sess.run(None, feed)
            t.append(time.perf_counter() - t0)
        if sum(map(sum, times)) > budget_s and len(times[0]) >= 2:
            break
    return a if np.median(times[0][1:] or times[0]) <= np.median(times[1][1:] or times[1]) else b


class Compiled:
    """``module`` (eval mode) as a callable on tensors -> tensor, through ``backend``."""

    def __init__(self, module: nn.Module, backend: str = "onnxruntime", name: str = "network", cache: Path | None = None):
        if backend not in BACKENDS:
            raise ValueError(f"backend {backend!r}: expected one of {BACKENDS}")
        self.module, self.backend, self.name, self.cache = module.eval(), backend, name, cache
        # (shapes without batch, threads allowed, batch of one) -> session, its inputs
        self.sessions: dict[tuple, tuple[object, list[str]]] = {}
        self.exports: dict[tuple, bytes] = {}  # shapes without batch -> the checked export, for the other batch sizes' session
        self.graphs: dict[tuple, torch.jit.ScriptModule] = {}  # full input shapes -> torch graph (torch backend, fallback)
        self.fell_back = ""  # why ONNX Runtime is not used, once it was tried and failed

    @property
    def runs_on(self) -> str:
        """What runs it, for a report beside its speed: ``onnxruntime``, or ``torch`` with why."""
        if self.backend == "torch":
            return "torch"
        return f"torch ({self.fell_back})" if self.fell_back else "onnxruntime"

    @property
    def per_shape(self) -> bool:
        """Whether each input shape, batch included, builds a graph of its own (torch, or after a fall-back)."""
        return self.backend == "torch" or bool(self.fell_back)

    @torch.no_grad()
    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor:
        if self.backend == "onnxruntime" and not self.fell_back:
            key = (tuple(tuple(x.shape[1:]) for x in inputs), torch.get_num_threads(), len(inputs[0]) == 1)
            got = self.sessions.get(key) or (self._session(key, inputs) if len(self.sessions) < MAX_SHAPES else None)
            if got is not None:
                sess, names = got
                return torch.from_numpy(sess.run(None, self._feed(inputs, names))[0])
        return self._graph(inputs)(*inputs)

    @staticmethod
    def _feed(inputs: Sequence[torch.Tensor], names: list[str]) -> dict[str, np.ndarray]:
        """The inputs by their export names (``in0, in1, ...``), those the session kept."""
        return {f"in{i}": x.numpy() for i, x in enumerate(inputs) if f"in{i}" in names}

    def _session(self, key: tuple, inputs: Sequence[torch.Tensor]) -> tuple[object, list[str]] | None:
        """The cached export, else a fresh one, checked against torch and kept; None after a failure."""
        ref = self.module(*inputs).numpy()
        cached = self.exports.get(key[0]) or self._cached(inputs)
        got = None if cached is None else self._checked(cached, inputs, ref, key[1])
        if got is None or isinstance(got, str):  # none cached, or stale (other weights) or damaged: export again
            try:
                model = onnx_bytes(self.module, inputs)
            except Exception as e:  # an op the exporter lacks: torch runs it
                return self._fall_back(f"ONNX export failed ({type(e).__name__}: {str(e).splitlines()[0][:120]})")
            got = self._checked(model, inputs, ref, key[1])
            if isinstance(got, str):
                return self._fall_back(got)
            self._keep(inputs, model)
            cached = model
        if key[1] > 1:  # the same export on one thread (checked above: the thread count does not change the graph)
            one = self._open(cached, 1)
            if not isinstance(one, str):
                got = faster(got, (one, got[1]), self._feed(inputs, got[1]))
        self.exports[key[0]] = cached
        self.sessions[key] = got
        if self.cache is not None:  # this export is the run's now: the stale ones go
            prune_others(self.cache)
        return got

    def _checked(self, model: bytes, inputs: Sequence[torch.Tensor], ref: np.ndarray, threads: int) -> tuple[object, list[str]] | str:
        """(session, its input names) when ``model`` gives torch's outputs ``ref`` on ``inputs``, else why not."""
        sess = self._open(model, threads)
        if isinstance(sess, str):
            return sess
        names = [i.name for i in sess.get_inputs()]  # the exporter drops inputs the network ignores
        got = sess.run(None, self._feed(inputs, names))[0]
        if not agrees(got, ref) and not self._agrees_nudged(sess, names, inputs):
            diff = float(np.abs(got - ref).max()) if got.shape == ref.shape else float("inf")
            return f"ONNX Runtime differs from torch by {diff:.2g} on the export example"
        return sess, names

    @staticmethod
    def _open(model: bytes, threads: int):
        """An ONNX Runtime session of ``model`` on ``threads`` intra-op threads, or why it cannot load."""
        import onnxruntime as ort

        try:
            return ort.InferenceSession(model, session_options(threads), providers=["CPUExecutionProvider"])
        except Exception as e:
            return f"ONNX Runtime cannot load the export ({type(e).__name__}: {str(e).splitlines()[0][:120]})"

    def _agrees_nudged(self, sess, names: list[str], inputs: Sequence[torch.Tensor]) -> bool:
        """Whether the session gives torch's outputs on the example scaled by 1 + :data:`NUDGE` (see there)."""
        nudged = [x * (1 + NUDGE) if x.is_floating_point() else x for x in inputs]
        return agrees(sess.run(None, self._feed(nudged, names))[0], self.module(*nudged).numpy())

    def _cache_file(self, inputs: Sequence[torch.Tensor]) -> Path | None:
        shapes = "_".join("x".join(str(d) for d in x.shape[1:]) for x in inputs)
        return None if self.cache is None else self.cache / f"{shapes}.onnx"

    def _cached(self, inputs: Sequence[torch.Tensor]) -> bytes | None:
        path = self._cache_file(inputs)
        try:
            return path.read_bytes() if path is not None and path.is_file() else None
        except OSError:
            return None

    def _keep(self, inputs: Sequence[torch.Tensor], model: bytes) -> None:
        """Write the export to the cache atomically; a folder we cannot write to just goes without."""
        path = self._cache_file(inputs)
        if path is None:
            return
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, lambda tmp: tmp.write_bytes(model))
        except OSError:
            pass

    def _fall_back(self, why: str) -> None:
        self.fell_back = why
        warnings.warn(f"{self.name}: {why}; running it in torch", RuntimeWarning, stacklevel=3)
        return None

    def _graph(self, inputs: Sequence[torch.Tensor]) -> nn.Module:
        """The module traced and frozen for this input shape (up to :data:`MAX_SHAPES`), else eager."""
        key = tuple(tuple(x.shape) for x in inputs)
        if key not in self.graphs and len(self.graphs) < MAX_SHAPES:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # tracer notices and torch.jit's deprecation
                self.graphs[key] = torch.jit.freeze(torch.jit.trace(self.module, tuple(inputs), check_trace=False))
        return self.graphs.get(key, self.module)
