"""The fast path: one precision and memory-layout policy for training and inference.

A :class:`FastPath` says how a network runs: ``precision`` ("fp32", "bf16" or "fp16"
autocast), ``channels_last`` (NHWC weights, which oneDNN's convolutions prefer) and
``compile`` (``torch.compile``). :func:`resolve` turns the user's wish (``"auto"`` or an
explicit value) into a policy for this machine:

- ``precision="auto"``: bf16 autocast on a CPU with AVX-512 BF16 or AMX (oneDNN runs bf16
  matmuls and convolutions natively there, about twice the fp32 rate) and on a CUDA device
  that supports bf16; fp32 on every other CPU, where bf16 would be emulated and slower.
- ``channels_last="auto"``: on when the model has a 2-D convolution.
- ``compile``: off unless asked; it pays back its minutes of compile time only on long runs.

``PERCEPTLAB_PRECISION=fp32`` in the environment overrides ``"auto"`` (to compare against
the reference, or on a machine where bf16 misbehaves). Every notebook records
:meth:`FastPath.describe` in its metrics.json, so a reader knows which path produced a
number. Autocast keeps weights and the optimizer in fp32; only the operations autocast
lists run in the low precision.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

__all__ = ["FastPath", "cpu_bf16_support", "resolve", "output_parity", "FP32"]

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
        """``model`` in channels_last (in place) and, if asked, compiled (a new module)."""
        if self.channels_last:
            model.to(memory_format=torch.channels_last)
        if self.compile:
            return torch.compile(model)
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

    def flat(out) -> torch.Tensor:
        if isinstance(out, torch.Tensor):
            return out.float().reshape(-1)
        if isinstance(out, dict):
            return torch.cat([flat(out[k]) for k in sorted(out)])
        return torch.cat([flat(o) for o in out])

    model.eval()
    ref = flat(model(x))
    if fast.channels_last:
        model.to(memory_format=torch.channels_last)
    with fast.autocast():
        got = flat(model(fast.inputs(x)))
    model.to(memory_format=torch.contiguous_format)
    return float((got - ref).norm() / ref.norm().clamp_min(1e-12))
