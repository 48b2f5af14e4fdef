"""One fit loop for every notebook: seeded, progress bars, per-epoch history,
checkpoint/resume and a best-epoch rule.

The loop is deliberately plain (no callbacks, no trainer object): each notebook passes
a ``loss_fn`` (or a ``step_fn`` when the update itself is special, e.g. PCGrad-style
gradient surgery) and an ``evaluate`` function, and gets back a :class:`FitResult`.

Resume guarantee: with ``checkpoint_dir`` set, a run interrupted after any epoch and
started again with the same arguments ends with the same weights and history (up to
the ``seconds`` entries) as one that was never interrupted. That holds because the
checkpoint carries the model, optimizer and scheduler states, the RNG states of Python,
numpy's global state, torch (CPU and CUDA) and of any ``torch.Generator`` attached to the
train loader, and, for ``steps_per_epoch``, the position inside the current pass over
the loader. Randomness drawn from private ``np.random.Generator`` objects inside a
dataset is not visible to the loop and is not restored. With ``extendable=False`` the
checkpoint of a *finished* run drops the optimizer and scheduler states (it resumes to
itself; training it for more epochs needs a fresh ``checkpoint_dir``).
"""

from __future__ import annotations

import copy
import random
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from perceptlab.accel import FastPath
from perceptlab.io import atomic_path
from perceptlab.seeding import seed_everything

__all__ = ["FitResult", "fit"]

_FORMAT = 1


@dataclass
class FitResult:
    """What :func:`fit` returns.

    history       one dict per epoch (index == ``entry["epoch"]``, 0-based): ``epoch``,
                  ``train_loss``, the mean of every key the loss/step function logged,
                  every key ``evaluate`` returned, ``lr`` (first parameter group, at the
                  start of the epoch) and ``seconds`` (wall time of the epoch).
    best_epoch    index into ``history`` chosen by ``select``.
    best_state    a CPU copy of the model's ``state_dict`` after ``best_epoch``.
    model         the trained model, with ``best_state`` loaded.
    resumed_from  index of the last epoch found in the checkpoint (training went on at
                  the next one), or None for a fresh run.
    """

    history: list[dict[str, float]]
    best_epoch: int
    best_state: dict[str, torch.Tensor]
    model: torch.nn.Module
    resumed_from: int | None = None
    checkpoint_dir: Path | None = field(default=None, repr=False)


# --------------------------------------------------------------------------- RNG state


def _loader_generators(loader) -> list[torch.Generator]:
    """torch.Generators that drive a DataLoader's shuffling, if the caller attached any."""
    found: list[torch.Generator] = []
    for obj in (
        loader,
        getattr(loader, "sampler", None),
        getattr(getattr(loader, "batch_sampler", None), "sampler", None),
    ):
        g = getattr(obj, "generator", None)
        if isinstance(g, torch.Generator) and all(g is not h for h in found):
            found.append(g)
    return found


def _rng_state(loader) -> dict[str, Any]:
    np_state = list(np.random.get_state())
    # as a tensor so the checkpoint loads with torch.load(weights_only=True)
    np_state[1] = torch.from_numpy(np.asarray(np_state[1], dtype=np.int64))
    state = {
        "python": random.getstate(),
        "numpy": tuple(np_state),
        "torch": torch.get_rng_state(),
        "loader": [g.get_state() for g in _loader_generators(loader)],
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any], loader) -> None:
    random.setstate(state["python"])
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
    torch.set_rng_state(state["torch"])
    gens = _loader_generators(loader)
    if len(gens) != len(state["loader"]):
        raise ValueError(
            "checkpoint has RNG states for "
            f"{len(state['loader'])} loader generator(s), this train_loader has {len(gens)}"
        )
    for g, s in zip(gens, state["loader"]):
        g.set_state(s)
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


# --------------------------------------------------------------------------- batches


class _Cycler:
    """Endless batches from a loader, remembering where the current pass started.

    For iteration-based training (``steps_per_epoch``), one "epoch" is a chunk of
    batches and passes over the loader run across chunk boundaries. To resume in the
    middle of a pass we store the RNG state from just before the pass's ``iter()`` call
    (which fixes the shuffle order) and how many batches of it were used, then replay.
    """

    def __init__(self, loader):
        self.loader = loader
        self.it: Iterator | None = None
        self.pass_rng: dict[str, Any] | None = None
        self.pass_batches = 0

    def next(self):
        for _ in range(2):
            if self.it is None:
                self.pass_rng = _rng_state(self.loader)
                self.it = iter(self.loader)
                self.pass_batches = 0
            try:
                batch = next(self.it)
            except StopIteration:
                if self.pass_batches == 0:
                    raise ValueError("train_loader yielded no batches") from None
                self.it = None
                continue
            self.pass_batches += 1
            return batch
        raise AssertionError("unreachable")

    def state(self) -> dict[str, Any]:
        return {"pass_rng": self.pass_rng if self.it is not None else None,
                "pass_batches": self.pass_batches if self.it is not None else 0}  # fmt: skip

    def restore(self, state: dict[str, Any], rng_after: dict[str, Any]) -> None:
        if state["pass_rng"] is None:  # the last epoch ended exactly at a pass boundary
            _set_rng_state(rng_after, self.loader)
            return
        _set_rng_state(state["pass_rng"], self.loader)
        self.pass_rng = state["pass_rng"]
        self.it = iter(self.loader)
        for _ in range(state["pass_batches"]):
            next(self.it)  # replay the consumed part of the pass; the data order is fixed
        self.pass_batches = state["pass_batches"]
        _set_rng_state(rng_after, self.loader)


# --------------------------------------------------------------------------- selection


def _select_index(select, history: list[dict[str, float]]) -> int:
    if select is None:
        return len(history) - 1
    if callable(select):
        idx = select(history)
        if isinstance(idx, bool) or not isinstance(idx, int | np.integer):
            raise ValueError(f"select callable must return an int epoch index, got {idx!r}")
        idx = int(idx)
        if not 0 <= idx < len(history):
            raise ValueError(f"select returned epoch {idx}, outside 0..{len(history) - 1}")
        return idx
    key, mode = select
    if key not in history[-1]:
        raise ValueError(f"select key {key!r} is not in the history; keys: {sorted(history[-1])}")
    vals = np.array([h.get(key, np.nan) for h in history], dtype=np.float64)
    if np.all(np.isnan(vals)):
        return len(history) - 1
    # NaN never wins; ties go to the earliest epoch
    return int(np.nanargmin(vals) if mode == "min" else np.nanargmax(vals))


def _check_select(select) -> None:
    if select is None or callable(select):
        return
    # a list is accepted too: papermill passes notebook parameters as JSON (no tuples)
    ok = isinstance(select, tuple | list) and len(select) == 2 and isinstance(select[0], str)
    if not (ok and select[1] in ("min", "max")):
        raise ValueError(
            "select must be None, a (key, 'min'|'max') tuple or a callable(history) -> int, "
            f"got {select!r}"
        )


def _cpu_state(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().to("cpu", copy=True) for k, v in model.state_dict().items()}


def _save(obj: Any, path: Path) -> None:
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def _load(path: Path) -> dict[str, Any]:
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a truncated or foreign file: say which one
        raise ValueError(f"cannot read checkpoint {path}: {exc}") from exc


def _load_model_state(model: torch.nn.Module, state, path: Path) -> None:
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise ValueError(
            f"checkpoint {path} does not match this model (different architecture or "
            f"shapes); delete it or pass resume=False. Details: {exc}"
        ) from exc


# --------------------------------------------------------------------------- fit


def fit(
    model: torch.nn.Module,
    train_loader: Iterable,
    *,
    loss_fn: Callable | None,
    optimizer: torch.optim.Optimizer | None,
    epochs: int,
    val_loader: Iterable | None = None,
    evaluate: Callable | None = None,
    scheduler=None,
    scheduler_interval: str = "epoch",
    steps_per_epoch: int | None = None,
    select=None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = True,
    extendable: bool = True,
    seed: int = 0,
    device: str | torch.device = "cpu",
    progress: bool = True,
    step_fn: Callable | None = None,
    grad_clip: float | None = None,
    desc: str = "train",
    fast: FastPath | None = None,
) -> FitResult:
    """Train ``model`` for ``epochs`` epochs and return a :class:`FitResult`.

    loss_fn(model, batch, device) -> loss tensor, or (loss, logs: dict[str, float]).
        The default step is zero_grad, loss, backward, optional ``grad_clip`` (max global
        L2 norm), optimizer.step(). A non-finite loss stops training with
        FloatingPointError naming the epoch and batch.
    step_fn(model, batch, optimizer, device, epoch) -> logs dict
        Replaces the default step entirely (multi-task gradient methods need it);
        ``loss_fn`` may then be None, ``grad_clip`` is the step function's business, and
        ``train_loss`` is the mean of ``logs["loss"]`` (NaN if it logs no "loss").
    steps_per_epoch
        If given, an epoch is that many batches drawn from the loader cycled endlessly
        (iteration-based training, paper 003); otherwise one full pass.
    evaluate(model, val_loader, device) -> dict[str, float]
        Run after every epoch in eval mode under ``torch.no_grad()``.
    scheduler, scheduler_interval
        ``scheduler.step()`` after every epoch ("epoch") or every optimizer step ("batch").
        A ReduceLROnPlateau is stepped per epoch with the ``select`` key's value (or the
        train loss).
    select
        None: the last epoch; ``(key, "min" | "max")``: the best value of a history key
        (NaN never wins, ties go to the earliest epoch); a callable ``history -> index``,
        which may pick any earlier epoch (e.g. best sum of per-task ranks), so the weights
        of every epoch are kept: in memory, or as ``epoch_XXXX.pt`` under
        ``checkpoint_dir``.
    checkpoint_dir, resume
        After every epoch ``last.pt`` (everything needed to continue) and ``best.pt``
        (weights of the selected epoch) are written atomically. With ``resume`` and a
        ``last.pt`` present, training continues after its epoch. A checkpoint written for
        another model, seed or ``steps_per_epoch`` raises ValueError naming the file.
    extendable
        True: a finished run's ``last.pt`` keeps the optimizer and scheduler states, so
        calling again with more ``epochs`` trains on. False: they are dropped at the last
        epoch (about 2/3 of an Adam checkpoint), and asking for more epochs raises.
    seed
        ``seed_everything(seed)`` is called first, so the same seed gives the same
        history.
    fast
        A :class:`perceptlab.accel.FastPath` (default: eager fp32). The model is put in
        its memory layout, the default step's ``loss_fn`` runs under its autocast (the
        loss is cast back to fp32 before backward; fp16 uses a gradient scaler). A
        ``step_fn`` or ``evaluate`` that wants the low precision enters
        ``fast.autocast()`` itself. ``fast.compile`` compiles the model in place, so the
        checkpoints keep the eager model's keys.
    """
    if epochs < 1:
        raise ValueError(f"epochs must be >= 1, got {epochs}")
    if scheduler_interval not in ("epoch", "batch"):
        raise ValueError(
            f"scheduler_interval must be 'epoch' or 'batch', got {scheduler_interval!r}"
        )
    if loss_fn is None and step_fn is None:
        raise ValueError("give loss_fn, or step_fn for a custom update")
    if step_fn is None and optimizer is None:
        raise ValueError("optimizer is required unless step_fn is given")
    if steps_per_epoch is not None and steps_per_epoch < 1:
        raise ValueError(f"steps_per_epoch must be >= 1, got {steps_per_epoch}")
    _check_select(select)

    seed_everything(seed)
    device = torch.device(device)
    model.to(device)
    fast = fast or FastPath(device_type=device.type)
    fast.prepare(model)
    scaler = torch.amp.GradScaler(device.type) if fast.needs_grad_scaler else None
    ckpt_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
    keep_all = callable(select)
    snapshots: list[dict[str, torch.Tensor]] = []  # per-epoch weights, callable select only
    history: list[dict[str, float]] = []
    best_epoch, best_state = -1, None
    start, resumed_from = 0, None
    cycler = _Cycler(train_loader) if steps_per_epoch is not None else None
    plateau = isinstance(scheduler, torch.optim.lr_scheduler.ReduceLROnPlateau)
    run_config = {"seed": seed, "steps_per_epoch": steps_per_epoch}

    last_path = ckpt_dir / "last.pt" if ckpt_dir is not None else None
    if last_path is not None and resume and last_path.exists():
        ckpt = _load(last_path)
        if ckpt.get("format") != _FORMAT:
            raise ValueError(f"checkpoint {last_path} has an unknown format")
        if ckpt["config"] != run_config:
            raise ValueError(
                f"checkpoint {last_path} was written with {ckpt['config']}, this run uses "
                f"{run_config}; use another checkpoint_dir or resume=False"
            )
        if ckpt["epoch"] + 1 > epochs:
            raise ValueError(
                f"checkpoint {last_path} already has {ckpt['epoch'] + 1} epochs, more than "
                f"epochs={epochs}; use another checkpoint_dir or resume=False"
            )
        _load_model_state(model, ckpt["model"], last_path)
        if ckpt.get("finished") and epochs > ckpt["epoch"] + 1:
            raise ValueError(
                f"checkpoint {last_path} is of a finished {ckpt['epoch'] + 1}-epoch run and "
                f"keeps no optimizer state to train on to epochs={epochs}; use another "
                "checkpoint_dir or resume=False"
            )
        if optimizer is not None and ckpt["optimizer"] is not None:
            try:
                optimizer.load_state_dict(ckpt["optimizer"])
            except (ValueError, KeyError) as exc:
                msg = f"checkpoint {last_path}: optimizer state does not match: {exc}"
                raise ValueError(msg) from exc
        if scheduler is not None and ckpt["scheduler"] is not None:
            scheduler.load_state_dict(ckpt["scheduler"])
        history = list(ckpt["history"])
        best_epoch, best_state = ckpt["best_epoch"], ckpt["best_state"]
        if keep_all:
            for i in range(len(history)):
                p = ckpt_dir / f"epoch_{i:04d}.pt"
                if not p.exists():
                    raise ValueError(f"checkpoint {p} is missing; needed by a callable select")
                snapshots.append(_load(p)["model"])
            best_state = snapshots[best_epoch]
        start = resumed_from = ckpt["epoch"]
        start += 1
        if cycler is not None:
            cycler.restore(ckpt["cycler"], ckpt["rng"])
        else:
            _set_rng_state(ckpt["rng"], train_loader)

    from tqdm.auto import tqdm

    epoch_bar = tqdm(
        range(start, epochs), desc=desc, disable=not progress, initial=start, total=epochs
    )
    for epoch in epoch_bar:
        t0 = time.perf_counter()
        lr = float(optimizer.param_groups[0]["lr"]) if optimizer is not None else float("nan")
        model.train()
        losses: list[float] = []
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}
        if cycler is not None:
            batches: Iterable = (cycler.next() for _ in range(steps_per_epoch))
            total = steps_per_epoch
        else:
            batches = train_loader
            total = len(train_loader) if hasattr(train_loader, "__len__") else None
        n_batches = 0
        for i, batch in enumerate(
            tqdm(batches, total=total, leave=False, disable=not progress, desc=f"epoch {epoch}")
        ):
            if step_fn is not None:
                logs = dict(step_fn(model, batch, optimizer, device, epoch) or {})
                loss_val = float(logs.pop("loss", float("nan")))
            else:
                optimizer.zero_grad(set_to_none=True)
                with fast.autocast():
                    out = loss_fn(model, batch, device)
                loss, logs = (out, {}) if isinstance(out, torch.Tensor) else out
                loss = loss.float()
                if not torch.isfinite(loss.detach()).all():
                    raise FloatingPointError(
                        f"non-finite loss {loss.item()} at epoch {epoch}, batch {i}"
                    )
                if scaler is not None:
                    scaler.scale(loss).backward()
                    scaler.unscale_(optimizer)
                else:
                    loss.backward()
                if grad_clip is not None:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
                if scaler is not None:
                    scaler.step(optimizer)
                    scaler.update()
                else:
                    optimizer.step()
                loss_val = float(loss.detach())
            losses.append(loss_val)
            for k, v in logs.items():
                sums[k] = sums.get(k, 0.0) + float(v)
                counts[k] = counts.get(k, 0) + 1
            if scheduler is not None and scheduler_interval == "batch" and not plateau:
                scheduler.step()
            n_batches += 1
        if n_batches == 0:
            raise ValueError("train_loader yielded no batches")

        entry: dict[str, float] = {"epoch": epoch, "train_loss": float(np.mean(losses))}
        entry.update({k: sums[k] / counts[k] for k in sums})
        if evaluate is not None:
            model.eval()
            with torch.no_grad():
                metrics = evaluate(model, val_loader, device)
            model.train()
            clash = set(metrics) & set(entry)
            if clash:
                raise ValueError(f"evaluate returned keys already used by training logs: {clash}")
            entry.update({k: float(v) for k, v in metrics.items()})
        entry["lr"] = lr
        if scheduler is not None and (scheduler_interval == "epoch" or plateau):
            if plateau:
                key = select[0] if isinstance(select, tuple | list) else "train_loss"
                scheduler.step(entry[key])
            else:
                scheduler.step()
        entry["seconds"] = time.perf_counter() - t0
        history.append(entry)

        if keep_all:
            snap = _cpu_state(model)
            snapshots.append(snap)
            if ckpt_dir is not None:
                _save({"epoch": epoch, "model": snap}, ckpt_dir / f"epoch_{epoch:04d}.pt")
        new_best = _select_index(select, history)
        if keep_all:
            best_state = snapshots[new_best]
        elif new_best == epoch:
            best_state = _cpu_state(model)
        best_epoch = new_best

        if ckpt_dir is not None:
            # a finished, non-extendable run is only ever read back: its optimizer and
            # scheduler states (2x the weights for Adam) are dropped to spare the disk
            finished = not extendable and epoch == epochs - 1
            # best.pt first: if we die between the two writes, last.pt still describes
            # the previous epoch and that epoch is simply redone.
            _save({"epoch": best_epoch, "model": best_state, "metrics": history[best_epoch]},
                  ckpt_dir / "best.pt")  # fmt: skip
            _save(
                {
                    "format": _FORMAT,
                    "config": run_config,
                    "epoch": epoch,
                    "model": model.state_dict(),
                    "optimizer": None if finished or optimizer is None else optimizer.state_dict(),
                    "scheduler": None if finished or scheduler is None else scheduler.state_dict(),
                    "finished": finished,
                    "history": history,
                    "best_epoch": best_epoch,
                    "best_state": None if keep_all else best_state,
                    "rng": _rng_state(train_loader),
                    "cycler": cycler.state() if cycler is not None else None,
                },
                last_path,
            )
        shown = {k: v for k, v in entry.items() if k not in ("epoch", "seconds")}
        epoch_bar.set_postfix({k: f"{v:.4g}" for k, v in list(shown.items())[:4]})

    epoch_bar.close()
    if best_state is None:  # unreachable: epochs >= 1 and the loop or checkpoint set it
        raise AssertionError("no epoch was trained")
    model.load_state_dict(best_state)
    return FitResult(
        history=history,
        best_epoch=best_epoch,
        best_state=copy.copy(best_state),
        model=model,
        resumed_from=resumed_from,
        checkpoint_dir=ckpt_dir,
    )
