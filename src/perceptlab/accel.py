"""The fast path: one precision and memory-layout policy for training and inference.

A :class:`FastPath` says how a network runs: ``precision`` ("fp32", "bf16" or "fp16"
autocast), ``channels_last`` (NHWC weights, which oneDNN's convolutions prefer) and
``compile`` (``torch.compile``). :func:`resolve` turns the user's wish (``"auto"`` or an
explicit value) into a policy for this machine:

- ``precision="auto"``: bf16 autocast on a CPU with AVX-512 BF16 or AMX (oneDNN runs bf16
  matmuls and convolutions natively there, about twice the fp32 rate) and on a CUDA device
  that supports bf16; fp32 on every other CPU, where bf16 would be emulated and slower.
- ``channels_last="auto"``: on when the model has a 2-D convolution.
- ``compile``: off unless asked; it pays back its minutes of compile time only on long runs
  (measured here for DONet training in bf16 channels_last: no gain per CPU-second, so the
  training default stays eager). It compiles the module in place (``Module.compile``), so
  the state-dict keys, and hence the checkpoints, are those of the eager model.

Inference gets two more steps (:func:`inference_runner`): batch norm folded into the
convolution before it (an eval-mode net then runs one operator where it ran two), and
``torch.inference_mode``. :func:`onnx_runner` exports the model with ``torch.onnx`` and runs
it in ONNX Runtime, the usual way to deploy such nets on a CPU. :func:`metric_parity`
compares task metrics of a fast variant with those of eager fp32 against a tolerance.

``PERCEPTLAB_PRECISION=fp32`` in the environment overrides ``"auto"`` (to compare against
the reference, or on a machine where bf16 misbehaves). Every notebook records
:meth:`FastPath.describe` in its metrics.json, so a reader knows which path produced a
number. Autocast keeps weights and the optimizer in fp32; only the operations autocast
lists run in the low precision.
"""

from __future__ import annotations

import contextlib
import copy
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

__all__ = [
    "FP32",
    "FastPath",
    "cpu_bf16_support",
    "fold_batchnorm",
    "inference_runner",
    "metric_parity",
    "onnx_runner",
    "output_parity",
    "resolve",
]

PRECISIONS = ("fp32", "bf16", "fp16")
_DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}


def cpu_bf16_support(cpuinfo: str | None = None) -> str | None:
    """The CPU feature that makes bf16 fast here ("amx_bf16" or "avx512_bf16"), else None.

    Reads ``/proc/cpuinfo`` (Linux); on other systems, or when the file is unreadable, the
    answer is None and the policy falls back to fp32. ``cpuinfo`` lets a test pass the
    text in.
    """
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text(errors="replace")
        except OSError:
            return None
    flags: set[str] = set()
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            flags.update(line.split(":", 1)[-1].split())
            break
    for feature in ("amx_bf16", "avx512_bf16"):
        if feature in flags:
            return feature
    return None


@dataclass(frozen=True)
class FastPath:
    """How a network runs; see the module docstring. Build one with :func:`resolve`."""

    precision: str = "fp32"
    channels_last: bool = False
    compile: bool = False
    device_type: str = "cpu"
    reason: str = "fp32 requested"

    def __post_init__(self):
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {self.precision!r}")
        if self.precision == "fp16" and self.device_type != "cuda":
            raise ValueError("precision 'fp16' needs a CUDA device; use 'bf16' or 'fp32'")

    @property
    def dtype(self) -> torch.dtype:
        """The autocast dtype (torch.float32 when autocast is off)."""
        return _DTYPES.get(self.precision, torch.float32)

    @property
    def needs_grad_scaler(self) -> bool:
        """fp16 gradients underflow without loss scaling; bf16 has fp32's exponent range."""
        return self.precision == "fp16"

    def autocast(self):
        """A context manager running the enclosed forward pass at ``precision``.

        Outputs of autocast regions may be bf16: call ``.float()`` before ``.numpy()``.
        """
        if self.precision == "fp32":
            return contextlib.nullcontext()
        return torch.autocast(self.device_type, dtype=self.dtype)

    def prepare(self, model: torch.nn.Module) -> torch.nn.Module:
        """``model`` in channels_last and, if asked, compiled; both in place, so the
        returned module is ``model`` and its state-dict keys are unchanged."""
        if self.channels_last:
            model.to(memory_format=torch.channels_last)
        if self.compile:
            model.compile(dynamic=False)
        return model

    def inputs(self, x: torch.Tensor) -> torch.Tensor:
        """An (N, C, H, W) input in the layout the prepared model prefers."""
        if self.channels_last and x.dim() == 4:
            return x.contiguous(memory_format=torch.channels_last)
        return x

    def describe(self) -> dict:
        """What ran, for metrics.json: precision, layout, compile, device and why."""
        return asdict(self)


FP32 = FastPath()


def _has_conv2d(model: torch.nn.Module | None) -> bool:
    return model is not None and any(isinstance(m, torch.nn.Conv2d) for m in model.modules())


def resolve(
    precision: str = "auto",
    channels_last: bool | str = "auto",
    compile: bool = False,
    device: str | torch.device = "cpu",
    model: torch.nn.Module | None = None,
) -> FastPath:
    """The :class:`FastPath` for ``device`` (and ``model``, for the layout choice).

    precision     "auto" | "fp32" | "bf16" | "fp16" (fp16 only on CUDA).
    channels_last "auto" (on for a model with Conv2d layers) | True | False.
    """
    device_type = torch.device(device).type
    if precision == "auto":
        forced = os.environ.get("PERCEPTLAB_PRECISION", "").strip()
        if forced:
            if forced not in PRECISIONS:
                raise ValueError(
                    f"PERCEPTLAB_PRECISION must be one of {PRECISIONS}, got {forced!r}"
                )
            precision, reason = forced, f"PERCEPTLAB_PRECISION={forced}"
        elif device_type == "cuda":
            if torch.cuda.is_bf16_supported():
                precision, reason = "bf16", "CUDA device with bf16 support"
            else:
                precision, reason = "fp16", "CUDA device without bf16: fp16 with a grad scaler"
        else:
            feature = cpu_bf16_support()
            if feature is not None and torch.backends.mkldnn.is_available():
                precision, reason = "bf16", f"CPU has {feature} (oneDNN bf16)"
            else:
                precision, reason = "fp32", "CPU without AVX-512 BF16 or AMX: fp32"
    else:
        reason = f"{precision} requested"
    if channels_last == "auto":
        channels_last = _has_conv2d(model)
    elif not isinstance(channels_last, bool):
        raise ValueError(f"channels_last must be 'auto', True or False, got {channels_last!r}")
    return FastPath(precision, channels_last, bool(compile), device_type, reason)


@torch.no_grad()
def output_parity(model: torch.nn.Module, x: torch.Tensor, fast: FastPath) -> float:
    """Relative L2 distance between ``model(x)`` on ``fast`` and in eager fp32.

    Works on a model returning a tensor, or a dict / tuple of tensors (concatenated).
    ``model`` is left in eval mode and its layout is restored to contiguous.
    """

    model.eval()
    ref = _flat(model(x))
    if fast.channels_last:
        model.to(memory_format=torch.channels_last)
    with fast.autocast():
        got = _flat(model(fast.inputs(x)))
    model.to(memory_format=torch.contiguous_format)
    return float((got - ref).norm() / ref.norm().clamp_min(1e-12))


def _flat(out) -> torch.Tensor:
    if isinstance(out, torch.Tensor):
        return out.float().reshape(-1)
    if isinstance(out, dict):
        return torch.cat([_flat(out[k]) for k in sorted(out)])
    return torch.cat([_flat(o) for o in out])


def _float(out):
    if isinstance(out, torch.Tensor):
        return out.float()
    if isinstance(out, dict):
        return {k: _float(v) for k, v in out.items()}
    if isinstance(out, tuple | list):
        return type(out)(_float(v) for v in out)
    return out


def _fold_sequential(seq: torch.nn.Sequential) -> int:
    """Fold each (Conv2d, BatchNorm2d) neighbour pair of ``seq`` in place; returns the count."""
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    names = list(seq._modules)
    n = 0
    for a, b in zip(names, names[1:], strict=False):
        conv, bn = seq._modules[a], seq._modules[b]
        if (
            isinstance(conv, torch.nn.Conv2d)
            and isinstance(bn, torch.nn.BatchNorm2d)
            and bn.track_running_stats
            and bn.running_mean is not None
        ):
            seq._modules[a] = fuse_conv_bn_eval(conv, bn)
            seq._modules[b] = torch.nn.Identity()
            n += 1
    return n


def _fold_named_pairs(module: torch.nn.Module) -> int:
    """Fold ``convK`` / ``bnK`` attribute pairs (torchvision's ResNet blocks) in place."""
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    n = 0
    for name, conv in list(module._modules.items()):
        if not (isinstance(conv, torch.nn.Conv2d) and name.startswith("conv")):
            continue
        bn_name = "bn" + name[4:]
        bn = module._modules.get(bn_name)
        if isinstance(bn, torch.nn.BatchNorm2d) and bn.running_mean is not None:
            module._modules[name] = fuse_conv_bn_eval(conv, bn)
            module._modules[bn_name] = torch.nn.Identity()
            n += 1
    return n


def fold_batchnorm(model: torch.nn.Module) -> tuple[torch.nn.Module, int]:
    """An eval-mode copy of ``model`` with batch norm folded into the convolutions.

    In eval mode ``bn(conv(x))`` is an affine map of ``conv(x)`` per channel, so it can be
    written into the convolution's weight and bias (``y = w' * x + b'`` with
    ``w' = w gamma / sqrt(var + eps)``). Folds every Conv2d directly followed by a
    BatchNorm2d inside an ``nn.Sequential`` (DONet, MobileNetV2, the ResNet downsample
    paths) and the ``convK`` / ``bnK`` pairs of torchvision's ResNet blocks; any other batch
    norm is left as it is. Returns ``(copy, number of folded pairs)``; ``model`` is untouched.
    Outputs agree with the original's eval mode to float rounding.
    """
    m = copy.deepcopy(model).eval()
    n = 0
    for mod in list(m.modules()):
        if isinstance(mod, torch.nn.Sequential):
            n += _fold_sequential(mod)
        n += _fold_named_pairs(mod)
    return m, n


def inference_runner(model: torch.nn.Module, fast: FastPath, fold: bool = True):
    """``runner(x) -> outputs`` (float32, same structure) running a copy of ``model`` on ``fast``.

    The copy is in eval mode, batch norm folded (``fold``), in ``fast``'s layout and, if
    ``fast.compile``, compiled; calls run under ``torch.inference_mode`` and ``fast``'s
    autocast. ``runner.model`` is the prepared module, ``runner.folded`` the number of
    folded batch norms. ``model`` itself is not changed.
    """
    if fold:
        m, n = fold_batchnorm(model)
    else:
        m, n = copy.deepcopy(model).eval(), 0
    m = fast.prepare(m)

    def run(x):
        with torch.inference_mode(), fast.autocast():
            return _float(m(fast.inputs(x)))

    run.model, run.folded, run.fast = m, n, fast
    return run


class OnnxUnavailable(RuntimeError):
    """ONNX Runtime (or the ``onnx`` package the exporter needs) is not installed here."""


def onnx_runner(model: torch.nn.Module, example: torch.Tensor, threads: int | None = None):
    """``runner(x) -> outputs`` running ``model`` exported to ONNX in ONNX Runtime (CPU).

    The model is exported in eval mode with ``torch.onnx.export`` (the TorchScript-based
    exporter, opset 17) with a dynamic batch axis, and run by an ``onnxruntime``
    ``InferenceSession`` on the CPU execution provider with ``threads`` intra-op threads
    (default: torch's current count). ONNX Runtime applies its own graph optimisations
    (batch norm folding, operator fusion). Outputs come back as float32 torch tensors in
    the model's structure: a tensor, or a dict with the model's keys. Raises
    :class:`OnnxUnavailable` when ``onnxruntime`` or ``onnx`` is missing.
    """
    import io
    import warnings

    try:
        import onnx  # noqa: F401  (the exporter needs it)
        import onnxruntime as ort
    except ImportError as exc:
        raise OnnxUnavailable(f"onnxruntime / onnx not installed ({exc})") from exc
    m = copy.deepcopy(model).eval().float()
    with torch.no_grad():
        ref = m(example)
    keys = sorted(ref) if isinstance(ref, dict) else None
    out_names = [f"out_{k}" for k in keys] if keys else ["out"]
    buf = io.BytesIO()
    with warnings.catch_warnings():  # the TorchScript exporter announces its deprecation
        warnings.simplefilter("ignore")

        class _Flat(torch.nn.Module):
            def __init__(self, inner):
                super().__init__()
                self.inner = inner

            def forward(self, x):
                out = self.inner(x)
                return tuple(out[k] for k in keys) if keys else out

        torch.onnx.export(
            _Flat(m),
            (example,),
            buf,
            dynamo=False,
            opset_version=17,
            input_names=["x"],
            output_names=out_names,
            dynamic_axes={"x": {0: "n"}, **{o: {0: "n"} for o in out_names}},
        )
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = int(threads or torch.get_num_threads())
    opts.inter_op_num_threads = 1
    # its workers sleep when a run ends instead of spinning: spinning bought nothing alone
    # (DONet at batch 20, 2 threads: 34.9 Hz, 35.0 without) and halved the torch call
    # that came next (21.6 -> 11.1 Hz)
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    session = ort.InferenceSession(buf.getvalue(), opts, providers=["CPUExecutionProvider"])

    def run(x):
        arr = x.detach().float().contiguous().cpu().numpy()
        outs = [torch.from_numpy(o) for o in session.run(out_names, {"x": arr})]
        return dict(zip(keys, outs, strict=True)) if keys else outs[0]

    run.model, run.session, run.onnx_bytes = m, session, len(buf.getvalue())
    return run


def metric_parity(
    reference: dict[str, float],
    variant: dict[str, float],
    rel_tol: float = 0.01,
    abs_tol: dict[str, float] | None = None,
) -> dict:
    """Does ``variant`` keep the task metrics of ``reference`` (eager fp32)?

    A metric passes when ``|variant - reference| <= abs_tol[name]`` if a tolerance in the
    metric's own unit is given (e.g. ``{"orientation_mae_deg": 1.0}``: within 1 degree),
    else when it is within ``rel_tol`` of the reference's magnitude (1 % by default).
    Returns ``{"ok": all passed, "checks": {name: {reference, variant, change,
    tolerance, ok}}}``; a metric missing from ``variant`` fails.
    """
    abs_tol = dict(abs_tol or {})
    checks = {}
    for name, ref in reference.items():
        ref = float(ref)
        got = variant.get(name)
        tol = abs_tol.get(name, rel_tol * abs(ref))
        if got is None:
            checks[name] = {"reference": ref, "variant": None, "tolerance": tol, "ok": False}
            continue
        change = float(got) - ref
        checks[name] = {
            "reference": ref,
            "variant": float(got),
            "change": change,
            "tolerance": tol,
            "ok": bool(abs(change) <= tol + 1e-12),
        }
    return {"ok": all(c["ok"] for c in checks.values()), "checks": checks}
