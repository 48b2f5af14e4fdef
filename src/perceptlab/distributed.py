"""Training on several processes: PyTorch DistributedDataParallel under ``torchrun``.

``torchrun --nproc_per_node=K script.py`` starts K copies of a script and tells each,
through the environment (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR``,
``MASTER_PORT``), who it is and where to meet. :func:`perceptlab.train.fit` reads that
environment and, when ``WORLD_SIZE`` > 1, trains with the pieces of this module:

- :func:`init`: joins the process group (gloo on the CPU, NCCL on CUDA);
- :func:`sync_batchnorm`: batch-norm layers become synchronized ones (statistics over
  the global batch: PyTorch's ``SyncBatchNorm`` on CUDA, which runs on GPUs only, and
  :class:`CPUSyncBatchNorm`, the same computation over gloo, on the CPU);
  :func:`unsync_batchnorm` puts the original layers back, which share the parameter
  and buffer tensors, so the optimizer and the caller's model keep working;
- :class:`DDP`: ``DistributedDataParallel`` that averages the gradients over the
  processes during ``backward`` and lets the step function reach the wrapped model's
  own attributes (``model.shared_parameters()``, ``model.weighting``);
- :func:`shard`: each process gets its part of every global batch. A torch
  ``DataLoader`` is rebuilt over a ``DistributedSampler`` (its seed is fit's seed, its
  epoch the number of passes, so every pass has its own order and a resumed run the
  same one), with ``batch_size / K`` per process; any other loader (e.g. the person
  networks' in-memory ``MixedLoader``) is iterated whole on every process, which must
  then draw the same batches everywhere (from its own seeded ``generator``), and each
  process keeps every K-th sample of each batch (:class:`RankShard`; a fingerprint of
  the first batch of every pass is compared across processes and a mismatch raises);
- :func:`mean_across`, :func:`broadcast`, :func:`gather`: metrics averaged over the
  processes, rank 0's evaluation sent to all, the per-process RNG states gathered for
  the checkpoint, which rank 0 alone writes.

Without torchrun (or with ``WORLD_SIZE=1``) none of this runs and fit is the plain
single-process loop.
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch.nn.modules.batchnorm import _BatchNorm
from torch.nn.parallel import DistributedDataParallel

__all__ = [
    "CPUSyncBatchNorm",
    "Context",
    "DDP",
    "RankShard",
    "DistributedLoader",
    "backend_for",
    "broadcast",
    "context",
    "gather",
    "init",
    "is_main",
    "mean_across",
    "rank_device",
    "shard",
    "shutdown",
    "slice_batch",
    "sync_batchnorm",
    "unsync_batchnorm",
]

# ranks > 0 seed torch's global generator (dropout) at seed + rank * this, so their
# dropout masks differ from rank 0's; rank 0 keeps the single-process stream
RANK_SEED_STRIDE = 1_000_003


@dataclass(frozen=True)
class Context:
    """Who this process is: ``rank`` of ``world_size`` (``local_rank`` on its machine)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def active(self) -> bool:
        """True when several processes train together."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the process that writes files and shows progress."""
        return self.rank == 0


def backend_for(device: str | torch.device) -> str:
    """The collective backend for ``device``: "nccl" on CUDA, "gloo" on the CPU."""
    return "nccl" if torch.device(device).type == "cuda" else "gloo"


def _env_int(name: str, default: int) -> int:
    raw = os.environ.get(name, "")
    if not raw.strip():
        return default
    try:
        return int(raw)
    except ValueError:
        raise ValueError(f"environment variable {name}={raw!r} is not an integer") from None


def context() -> Context:
    """This process's :class:`Context`: from the joined process group, else single."""
    if dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1:
        return Context(dist.get_rank(), dist.get_world_size(), _env_int("LOCAL_RANK", 0))
    return Context()


def init(device: str | torch.device = "cpu", timeout_s: float = 600.0) -> Context:
    """Join the process group torchrun describes in the environment; idempotent.

    Without torchrun (no ``WORLD_SIZE``, or 1) nothing happens and the single-process
    :class:`Context` is returned. ``timeout_s`` bounds how long a collective waits for a
    process that died (torchrun normally stops the others first).
    """
    world = _env_int("WORLD_SIZE", 1)
    if world <= 1 or not dist.is_available():
        return Context()
    if not dist.is_initialized():
        for name in ("RANK", "MASTER_ADDR", "MASTER_PORT"):
            if name not in os.environ:
                raise ValueError(
                    f"WORLD_SIZE={world} but {name} is not set: start the processes with "
                    "torchrun (or set RANK, MASTER_ADDR and MASTER_PORT)"
                )
        backend = backend_for(device)
        if backend == "nccl":
            torch.cuda.set_device(_env_int("LOCAL_RANK", 0))
        timeout = datetime.timedelta(seconds=timeout_s)
        store, rank, world = next(dist.rendezvous("env://", timeout=timeout))
        # torchrun keeps its store across restarts: without a per-attempt prefix a
        # restarted process can read a dead one's address and fail to connect
        attempt = os.environ.get("TORCHELASTIC_RESTART_COUNT", "0")
        store = dist.PrefixStore(f"perceptlab/attempt_{attempt}", store)
        dist.init_process_group(backend, store=store, rank=rank, world_size=world,
                                timeout=timeout)  # fmt: skip
    return context()


def shutdown() -> None:
    """Leave the process group (if one was joined)."""
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def is_main() -> bool:
    """True on rank 0 and in a single process: who writes files."""
    return context().is_main


def rank_device(device: torch.device, ctx: Context) -> torch.device:
    """``cuda`` without an index becomes this process's GPU, ``cuda:LOCAL_RANK``."""
    if not ctx.active or device.type != "cuda":
        return device
    if device.index is None:
        device = torch.device("cuda", ctx.local_rank)
    torch.cuda.set_device(device)
    return device


# --------------------------------------------------------------------------- model


class _SumOverProcesses(torch.autograd.Function):
    """Differentiable all-reduce (sum): the gradient of a sum over processes is the sum
    of the processes' gradients."""

    @staticmethod
    def forward(ctx, t: torch.Tensor) -> torch.Tensor:
        t = t.clone()
        dist.all_reduce(t)
        return t

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        grad = grad.clone()
        dist.all_reduce(grad)
        return grad


class CPUSyncBatchNorm(_BatchNorm):
    """Batch norm whose training statistics are those of the global batch, on any backend.

    PyTorch's ``SyncBatchNorm`` runs on GPUs only; this is the same computation for CPU
    processes (gloo): the per-channel sum and count, then the sum of squared deviations
    from the global mean, are summed over the processes with a differentiable
    all-reduce (so the backward pass sums the gradients of the statistics as well), and
    the running statistics are updated with the global mean and unbiased variance. In
    eval mode, or outside a process group, it is plain batch norm. Input (N, C, ...).
    """

    def _check_input_dim(self, input: torch.Tensor) -> None:
        if input.dim() < 2:
            raise ValueError(f"expected an input of 2 or more dims (N, C, ...), got {input.dim()}")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self._check_input_dim(x)
        if not (self.training and dist.is_initialized() and dist.get_world_size() > 1):
            return super().forward(x)
        all_reduce = _SumOverProcesses.apply
        c = x.shape[1]
        dims = [0, *range(2, x.dim())]
        shape = [1, c] + [1] * (x.dim() - 2)
        count = torch.full((1,), x.numel() // c, dtype=x.dtype, device=x.device)
        total = all_reduce(torch.cat([x.sum(dims), count]))
        n = total[c]
        mean = total[:c] / n
        var = all_reduce(((x - mean.view(shape)) ** 2).sum(dims)) / n  # biased, as BN's
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)
                m = self.momentum
                m = 1.0 / float(self.num_batches_tracked) if m is None else m
                self.running_mean.mul_(1 - m).add_(mean.detach(), alpha=m)
                unbiased = var.detach() * n / (n - 1).clamp_min(1)
                self.running_var.mul_(1 - m).add_(unbiased, alpha=m)
        y = (x - mean.view(shape)) * torch.rsqrt(var.view(shape) + self.eps)
        if self.affine:
            y = y * self.weight.view(shape) + self.bias.view(shape)
        return y


def _sync_copy(bn: _BatchNorm, device: torch.device) -> torch.nn.Module:
    """A synchronized twin of ``bn`` sharing its parameter and buffer tensors."""
    if device.type == "cuda":
        return torch.nn.SyncBatchNorm.convert_sync_batchnorm(bn)
    new = CPUSyncBatchNorm(bn.num_features, bn.eps, bn.momentum, bn.affine,
                           bn.track_running_stats)  # fmt: skip
    if bn.affine:
        new.weight, new.bias = bn.weight, bn.bias
    if bn.track_running_stats:
        new.running_mean, new.running_var = bn.running_mean, bn.running_var
        new.num_batches_tracked = bn.num_batches_tracked
    new.train(bn.training)
    return new


def sync_batchnorm(
    model: torch.nn.Module, device: torch.device | str = "cpu"
) -> list[tuple[torch.nn.Module, str, torch.nn.Module]]:
    """Replace every batch-norm layer of ``model`` in place by a synchronized one:
    PyTorch's ``SyncBatchNorm`` on CUDA, :class:`CPUSyncBatchNorm` on the CPU.

    The new layers share the old ones' parameter and buffer tensors (so an optimizer
    built over ``model.parameters()`` still holds the right tensors). Returns the swaps
    for :func:`unsync_batchnorm`. Call it after the model is on its device and in its
    memory layout (moving it later would replace the shared buffers).
    """
    device = torch.device(device)
    swaps = []
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            synced = isinstance(child, torch.nn.SyncBatchNorm | CPUSyncBatchNorm)
            if isinstance(child, _BatchNorm) and not synced:
                setattr(parent, name, _sync_copy(child, device))
                swaps.append((parent, name, child))
    return swaps


def unsync_batchnorm(swaps) -> None:
    """Put the original batch-norm layers of :func:`sync_batchnorm` back."""
    for parent, name, original in reversed(swaps):
        original.train(getattr(parent, name).training)
        setattr(parent, name, original)


class DDP(DistributedDataParallel):
    """``DistributedDataParallel`` whose unknown attributes are the wrapped model's,
    so a step function written for the plain model (``model.shared_parameters()``)
    runs unchanged on the wrapper."""

    def __getattr__(self, name: str):
        try:
            return super().__getattr__(name)
        except AttributeError:
            return getattr(self.module, name)


def wrap(model: torch.nn.Module, device: torch.device) -> DDP:
    """``model`` (already on ``device``) in :class:`DDP`; rank 0's weights are sent to all."""
    ids = [device.index] if device.type == "cuda" else None
    return DDP(model, device_ids=ids)


# --------------------------------------------------------------------------- data


def _first_tensor(batch) -> torch.Tensor | None:
    if isinstance(batch, torch.Tensor):
        return batch
    items = batch.values() if isinstance(batch, dict) else batch
    if isinstance(batch, dict | list | tuple):
        for v in items:
            t = _first_tensor(v)
            if t is not None:
                return t
    return None


def slice_batch(batch, rank: int, world_size: int):
    """Every ``world_size``-th sample of ``batch`` from ``rank`` on (dim 0 of every
    tensor of the batch's length, in dicts, tuples and lists); other leaves unchanged.

    Strided rather than contiguous: a batch that holds its groups one after the other
    (the person MixedLoader's orientation part, persons, non-persons) gives every
    process a share of every group.
    """
    first = _first_tensor(batch)
    if first is None or first.dim() == 0:
        raise ValueError("slice_batch: the batch holds no tensor with a sample dimension")
    n = first.shape[0]
    if n < world_size:
        raise ValueError(
            f"a batch of {n} samples cannot be split over {world_size} processes; "
            "raise the batch size"
        )

    def cut(x):
        if isinstance(x, torch.Tensor):
            return x[rank::world_size] if x.dim() > 0 and x.shape[0] == n else x
        if isinstance(x, dict):
            return {k: cut(v) for k, v in x.items()}
        if isinstance(x, tuple | list):
            return type(x)(cut(v) for v in x)
        return x

    return cut(batch)


def _fingerprint(batch) -> float:
    """A number that differs when two processes hold different batches."""
    total = 0.0

    def add(x):
        nonlocal total
        if isinstance(x, torch.Tensor) and x.numel():
            v = x.detach().double()
            w = torch.arange(1, v.numel() + 1, dtype=torch.float64)
            total += float((torch.nan_to_num(v.reshape(-1)) * w).sum())
        elif isinstance(x, dict):
            for v in x.values():
                add(v)
        elif isinstance(x, tuple | list):
            for v in x:
                add(v)

    add(batch)
    return total


class RankShard:
    """This process's part of every batch of ``loader`` (see :func:`slice_batch`).

    Every process iterates the whole loader, so it must yield the same batches on all
    of them; the loader's ``generator`` (shuffling, augmentation) is exposed for fit's
    checkpoint. The first batch of every pass is compared across processes.
    """

    def __init__(self, loader, ctx: Context):
        self.loader, self.ctx = loader, ctx

    @property
    def generator(self):
        return getattr(self.loader, "generator", None)

    def __len__(self) -> int:
        return len(self.loader)

    def __iter__(self):
        for i, batch in enumerate(self.loader):
            if i == 0:
                _check_same_everywhere(_fingerprint(batch))
            yield slice_batch(batch, self.ctx.rank, self.ctx.world_size)


def _check_same_everywhere(value: float) -> None:
    t = torch.tensor([value, -value], dtype=torch.float64)
    if dist.get_backend() == "nccl":
        t = t.cuda()
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    hi, lo = float(t[0]), -float(t[1])
    if hi != lo:
        raise RuntimeError(
            "the train loader yields different batches on different processes; under "
            "torchrun a loader that is not a torch DataLoader must draw its order from "
            "its own seeded generator (not from the global RNG, which differs per rank)"
        )


class DistributedLoader:
    """A torch ``DataLoader`` over a ``DistributedSampler``: each process reads only
    its samples. The sampler's epoch is the number of passes started (kept in fit's
    checkpoint through :meth:`fit_state`), so every pass is shuffled anew."""

    def __init__(self, loader: torch.utils.data.DataLoader, ctx: Context, seed: int):
        from torch.utils.data import DataLoader, DistributedSampler, IterableDataset, RandomSampler

        if isinstance(loader.dataset, IterableDataset):
            raise ValueError("under torchrun fit cannot shard a DataLoader of an IterableDataset")
        if loader.batch_size is None:
            raise ValueError(
                "under torchrun fit shards a DataLoader by its batch_size; this one has a "
                "custom batch_sampler"
            )
        if loader.batch_size % ctx.world_size:
            raise ValueError(
                f"batch_size {loader.batch_size} is not divisible by the {ctx.world_size} "
                "processes (the global batch is split evenly)"
            )
        self.sampler = DistributedSampler(
            loader.dataset,
            num_replicas=ctx.world_size,
            rank=ctx.rank,
            shuffle=isinstance(loader.sampler, RandomSampler),
            seed=seed,
            drop_last=loader.drop_last,
        )
        extra = {}
        if loader.num_workers > 0:
            extra = {"prefetch_factor": loader.prefetch_factor,
                     "persistent_workers": loader.persistent_workers}  # fmt: skip
        self.loader = DataLoader(
            loader.dataset,
            batch_size=loader.batch_size // ctx.world_size,
            sampler=self.sampler,
            num_workers=loader.num_workers,
            collate_fn=loader.collate_fn,
            pin_memory=loader.pin_memory,
            drop_last=loader.drop_last,
            timeout=loader.timeout,
            worker_init_fn=loader.worker_init_fn,
            generator=loader.generator,
            **extra,
        )
        self.passes = 0

    @property
    def generator(self):
        return self.loader.generator

    def __len__(self) -> int:
        return len(self.loader)

    def __iter__(self):
        self.sampler.set_epoch(self.passes)
        self.passes += 1
        return iter(self.loader)

    def fit_state(self) -> dict:
        return {"passes": self.passes}

    def load_fit_state(self, state: dict) -> None:
        self.passes = int(state["passes"])


def shard(loader, ctx: Context, seed: int = 0):
    """This process's view of ``loader`` (see the module docstring)."""
    if isinstance(loader, torch.utils.data.DataLoader):
        return DistributedLoader(loader, ctx, seed)
    return RankShard(loader, ctx)


# --------------------------------------------------------------------------- collectives


def gather(obj: Any) -> list[Any]:
    """Every process's ``obj`` (picklable), in rank order, on every process."""
    out: list[Any] = [None] * dist.get_world_size()
    dist.all_gather_object(out, obj)
    return out


def broadcast(obj: Any) -> Any:
    """Rank 0's ``obj`` on every process."""
    box = [obj if dist.get_rank() == 0 else None]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def mean_across(values: dict[str, float]) -> dict[str, float]:
    """Each key's mean over the processes that have it (e.g. per-rank train losses)."""
    out: dict[str, list[float]] = {}
    for part in gather({k: float(v) for k, v in values.items()}):
        for k, v in part.items():
            out.setdefault(k, []).append(v)
    return {k: sum(v) / len(v) for k, v in out.items()}


def barrier() -> None:
    """Wait until every process is here."""
    dist.barrier()
