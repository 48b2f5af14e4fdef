import numpy as np
import pytest
import torch
from torch import nn
from torch.utils.data import DataLoader, TensorDataset

from perceptlab.train import fit


def blobs(n=128, seed=0):
    g = torch.Generator().manual_seed(seed)
    y = torch.randint(0, 2, (n,), generator=g)
    x = torch.randn(n, 2, generator=g) * 0.5 + (2.0 * y[:, None] - 1.0) * 1.5
    return TensorDataset(x, y)


def make_model(seed=123, hidden=8, dropout=0.2):
    torch.manual_seed(seed)
    return nn.Sequential(nn.Linear(2, hidden), nn.ReLU(), nn.Dropout(dropout), nn.Linear(hidden, 2))


def xent(model, batch, device):
    x, y = (t.to(device) for t in batch)
    logits = model(x)
    loss = nn.functional.cross_entropy(logits, y)
    return loss, {"acc": (logits.argmax(1) == y).float().mean().item()}


def evaluate(model, loader, device):
    losses, correct, n = [], 0, 0
    for x, y in loader:
        logits = model(x)
        losses.append(nn.functional.cross_entropy(logits, y, reduction="sum").item())
        correct += (logits.argmax(1) == y).sum().item()
        n += len(y)
    return {"val_loss": sum(losses) / n, "val_acc": correct / n}


def setup(seed=123, lr=0.05, shuffle=True, scheduler=False):
    model = make_model(seed)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=1, gamma=0.7) if scheduler else None
    train = DataLoader(blobs(128, 0), batch_size=16, shuffle=shuffle)
    val = DataLoader(blobs(64, 1), batch_size=32)
    return model, opt, sched, train, val


def strip(history):
    return [{k: v for k, v in h.items() if k != "seconds"} for h in history]


def states_equal(a, b):
    return all(torch.equal(a[k], b[k]) for k in a) and a.keys() == b.keys()


def test_loss_decreases_and_history_shape():
    model, opt, _, train, val = setup()
    res = fit(model, train, loss_fn=xent, optimizer=opt, epochs=5, val_loader=val,
              evaluate=evaluate, progress=False)  # fmt: skip
    h = res.history
    assert len(h) == 5 and [e["epoch"] for e in h] == list(range(5))
    assert h[-1]["train_loss"] < 0.5 * h[0]["train_loss"]
    assert h[-1]["val_acc"] > 0.95
    assert set(h[0]) == {"epoch", "train_loss", "acc", "val_loss", "val_acc", "lr", "seconds"}
    assert all(e["lr"] == 0.05 for e in h)
    # select=None: the last epoch, and the returned model holds those weights
    assert res.best_epoch == 4 and res.resumed_from is None
    assert states_equal(res.best_state, res.model.state_dict())


def test_select_rules():
    model, opt, _, train, val = setup()
    res = fit(model, train, loss_fn=xent, optimizer=opt, epochs=4, val_loader=val,
              evaluate=evaluate, select=("val_loss", "min"), progress=False)  # fmt: skip
    vals = [e["val_loss"] for e in res.history]
    assert res.best_epoch == int(np.argmin(vals))
    # the weights returned are the selected epoch's: re-evaluating gives its val_loss
    res.model.eval()
    with torch.no_grad():
        again = evaluate(res.model, val, "cpu")["val_loss"]
    assert again == pytest.approx(vals[res.best_epoch], rel=1e-6)

    model, opt, _, train, val = setup()
    res_max = fit(model, train, loss_fn=xent, optimizer=opt, epochs=3, val_loader=val,
                  evaluate=evaluate, select=("val_acc", "max"), progress=False)  # fmt: skip
    assert res_max.best_epoch == int(np.argmax([e["val_acc"] for e in res_max.history]))
    # a JSON-style list works like the tuple (papermill parameters have no tuples)
    model, opt, _, train, val = setup()
    res_list = fit(model, train, loss_fn=xent, optimizer=opt, epochs=3, val_loader=val,
                   evaluate=evaluate, select=["val_acc", "max"], progress=False)  # fmt: skip
    assert strip(res_list.history) == strip(res_max.history)
    assert res_list.best_epoch == res_max.best_epoch

    with pytest.raises(ValueError, match="not in the history"):
        fit(
            *setup()[:1],
            setup()[3],
            loss_fn=xent,
            optimizer=torch.optim.SGD(make_model().parameters(), lr=0.1),
            epochs=1,
            select=("nope", "min"),
            progress=False,
        )
    with pytest.raises(ValueError, match="select must be"):
        model, opt, _, train, _ = setup()
        fit(model, train, loss_fn=xent, optimizer=opt, epochs=1, select=("x", "low"))


def test_callable_select_can_pick_an_earlier_epoch():
    # reference: the weights after exactly 2 epochs (index 1)
    model, opt, _, train, _ = setup()
    two = fit(model, train, loss_fn=xent, optimizer=opt, epochs=2, progress=False)
    model, opt, _, train, _ = setup()
    seen = []

    def pick_second(history):
        seen.append(len(history))
        return min(1, len(history) - 1)

    res = fit(model, train, loss_fn=xent, optimizer=opt, epochs=4, select=pick_second,
              progress=False)  # fmt: skip
    assert res.best_epoch == 1 and seen == [1, 2, 3, 4]
    assert states_equal(res.best_state, two.best_state)
    assert states_equal(res.model.state_dict(), two.best_state)


def test_same_seed_same_history_different_seed_differs():
    runs = []
    for seed in (0, 0, 1):
        model, opt, _, train, val = setup()
        runs.append(fit(model, train, loss_fn=xent, optimizer=opt, epochs=2, val_loader=val,
                        evaluate=evaluate, seed=seed, progress=False))  # fmt: skip
    assert strip(runs[0].history) == strip(runs[1].history)
    assert states_equal(runs[0].best_state, runs[1].best_state)
    assert strip(runs[0].history) != strip(runs[2].history)


class Interrupt(Exception):
    pass


def run_with_checkpoint(ckpt, epochs, interrupt_at=None, steps_per_epoch=None, every=1):
    model, opt, sched, train, val = setup(scheduler=True)

    def ev(model, loader, device):
        if interrupt_at is not None and len(calls) == interrupt_at:
            raise Interrupt
        calls.append(1)
        return evaluate(model, loader, device)

    calls = []
    return fit(model, train, loss_fn=xent, optimizer=opt, scheduler=sched, epochs=epochs,
               val_loader=val, evaluate=ev, select=("val_loss", "min"), checkpoint_dir=ckpt,
               steps_per_epoch=steps_per_epoch, checkpoint_every=every,
               progress=False)  # fmt: skip


@pytest.mark.parametrize("steps_per_epoch", [None, 3])
def test_resume_after_interruption_matches_uninterrupted(tmp_path, steps_per_epoch):
    # dropout + shuffling + Adam + StepLR: every piece of state has to come back.
    # With steps_per_epoch=3 and 8 batches per pass, epoch 2 ends mid-pass.
    full = run_with_checkpoint(tmp_path / "full", 4, steps_per_epoch=steps_per_epoch)
    with pytest.raises(Interrupt):
        run_with_checkpoint(tmp_path / "cut", 4, interrupt_at=2, steps_per_epoch=steps_per_epoch)
    assert (tmp_path / "cut" / "last.pt").exists()
    resumed = run_with_checkpoint(tmp_path / "cut", 4, steps_per_epoch=steps_per_epoch)
    assert resumed.resumed_from == 1
    assert strip(resumed.history) == strip(full.history)
    assert resumed.best_epoch == full.best_epoch
    assert states_equal(resumed.best_state, full.best_state)
    # the last weights too, not only the selected ones
    last_full = torch.load(tmp_path / "full" / "last.pt", weights_only=True)["model"]
    last_cut = torch.load(tmp_path / "cut" / "last.pt", weights_only=True)["model"]
    assert states_equal(last_full, last_cut)
    best = torch.load(tmp_path / "cut" / "best.pt", weights_only=True)
    assert best["epoch"] == full.best_epoch and states_equal(best["model"], full.best_state)
    # a finished run resumes to itself without training
    again = run_with_checkpoint(tmp_path / "cut", 4, steps_per_epoch=steps_per_epoch)
    assert again.resumed_from == 3 and strip(again.history) == strip(full.history)
    assert states_equal(again.best_state, full.best_state)


def test_checkpoint_every_k_epochs_resumes_to_the_same_run(tmp_path, monkeypatch):
    import perceptlab.train as train_pkg

    written = []
    real = train_pkg._write_checkpoint
    monkeypatch.setattr(
        train_pkg,
        "_write_checkpoint",
        lambda *a, epoch, **kw: (written.append(epoch), real(*a, epoch=epoch, **kw)),
    )
    full = run_with_checkpoint(tmp_path / "full", 7, every=3)
    assert written == [2, 5, 6]  # every third epoch and the last
    written.clear()
    with pytest.raises(Interrupt):  # killed in epoch 5, before its checkpoint
        run_with_checkpoint(tmp_path / "cut", 7, interrupt_at=5, every=3)
    assert written == [2]
    resumed = run_with_checkpoint(tmp_path / "cut", 7, every=3)
    assert resumed.resumed_from == 2  # epochs 3 and 4 are trained again
    assert strip(resumed.history) == strip(full.history)
    assert states_equal(resumed.best_state, full.best_state)
    with pytest.raises(ValueError, match="checkpoint_every must be >= 1"):
        run_with_checkpoint(tmp_path / "bad", 2, every=0)


def test_finished_run_that_is_not_extendable_drops_the_optimizer_state(tmp_path):
    def go(ckpt, epochs, extendable):
        model, opt, sched, train, val = setup(scheduler=True)
        return fit(
            model,
            train,
            loss_fn=xent,
            optimizer=opt,
            scheduler=sched,
            epochs=epochs,
            val_loader=val,
            evaluate=evaluate,
            select=("val_loss", "min"),
            checkpoint_dir=ckpt,
            extendable=extendable,
            progress=False,
        )

    a = go(tmp_path / "a", 3, False)
    last = torch.load(tmp_path / "a" / "last.pt", weights_only=True)
    assert last["finished"] and last["optimizer"] is None and last["scheduler"] is None
    again = go(tmp_path / "a", 3, False)  # resumes to itself without training
    assert again.resumed_from == 2 and states_equal(again.best_state, a.best_state)
    with pytest.raises(ValueError, match=r"finished 3-epoch run.*epochs=5"):
        go(tmp_path / "a", 5, False)
    # the default keeps them: the same run trains on to 5 epochs
    go(tmp_path / "b", 3, True)
    assert torch.load(tmp_path / "b" / "last.pt", weights_only=True)["optimizer"] is not None
    assert go(tmp_path / "b", 5, True).resumed_from == 2


def test_checkpoint_from_other_model_raises_naming_file(tmp_path):
    model, opt, _, train, _ = setup()
    fit(model, train, loss_fn=xent, optimizer=opt, epochs=1, checkpoint_dir=tmp_path,
        progress=False)  # fmt: skip
    other = make_model(hidden=16)
    with pytest.raises(ValueError, match=r"last\.pt.*does not match this model"):
        fit(other, train, loss_fn=xent, optimizer=torch.optim.SGD(other.parameters(), lr=0.1),
            epochs=2, checkpoint_dir=tmp_path, progress=False)  # fmt: skip
    # resume=False ignores it and starts afresh
    res = fit(other, train, loss_fn=xent, optimizer=torch.optim.SGD(other.parameters(), lr=0.1),
              epochs=1, checkpoint_dir=tmp_path, resume=False, progress=False)  # fmt: skip
    assert res.resumed_from is None


def test_steps_per_epoch_cycles_the_loader():
    data = TensorDataset(torch.arange(10.0)[:, None], torch.zeros(10, dtype=torch.long))
    loader = DataLoader(data, batch_size=2, shuffle=False)  # 5 batches per pass
    seen = []
    model = nn.Linear(1, 2)

    def loss_fn(model, batch, device):
        seen.append(int(batch[0][0, 0]) // 2)
        return nn.functional.cross_entropy(model(batch[0]), batch[1])

    res = fit(model, loader, loss_fn=loss_fn, optimizer=torch.optim.SGD(model.parameters(), 0.1),
              epochs=4, steps_per_epoch=3, progress=False)  # fmt: skip
    assert len(res.history) == 4
    assert seen == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0, 1]


def test_step_fn_replaces_default_step_and_batch_scheduler():
    model, opt, _, train, _ = setup(lr=0.1)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda step: 0.5**step)
    calls = []

    def step_fn(model, batch, optimizer, device, epoch):
        optimizer.zero_grad()
        loss, _ = xent(model, batch, device)
        loss.backward()
        optimizer.step()
        calls.append(epoch)
        return {"loss": loss.item(), "custom": 2.0}

    res = fit(model, train, loss_fn=None, optimizer=opt, epochs=2, step_fn=step_fn,
              scheduler=sched, scheduler_interval="batch", progress=False)  # fmt: skip
    assert calls == [0] * 8 + [1] * 8
    assert res.history[1]["custom"] == 2.0 and np.isfinite(res.history[1]["train_loss"])
    # lr is recorded at the start of each epoch; LambdaLR halves it after every batch
    assert res.history[0]["lr"] == pytest.approx(0.1)
    assert res.history[1]["lr"] == pytest.approx(0.1 * 0.5**8)


def test_bad_arguments_and_nonfinite_loss():
    model, opt, _, train, _ = setup()
    with pytest.raises(ValueError, match="epochs"):
        fit(model, train, loss_fn=xent, optimizer=opt, epochs=0)
    with pytest.raises(ValueError, match="loss_fn"):
        fit(model, train, loss_fn=None, optimizer=opt, epochs=1)
    with pytest.raises(FloatingPointError, match="epoch 0, batch 0"):
        fit(model, train, loss_fn=lambda m, b, d: m(b[0]).sum() * float("nan"), optimizer=opt,
            epochs=1, progress=False)  # fmt: skip


# --------------------------------------------------------------------------- fast path, GPU path


def test_fast_path_for_another_device_type_is_refused():
    from perceptlab.accel import FastPath

    model, opt, _, train, _ = setup()
    with pytest.raises(ValueError, match="device type 'cuda'"):
        fit(model, train, loss_fn=xent, optimizer=opt, epochs=1, progress=False,
            fast=FastPath("fp16", device_type="cuda", reason="test"))  # fmt: skip


def test_move_batch_keeps_the_structure():
    from perceptlab.train.epoch import move_batch

    batch = {"x": torch.ones(2, 3), "pair": (torch.zeros(2), [torch.arange(2)]), "name": "a"}
    out = move_batch(batch, torch.device("cpu"), pin=False)
    assert out["name"] == "a" and isinstance(out["pair"], tuple)
    assert isinstance(out["pair"][1], list) and torch.equal(out["pair"][1][0], torch.arange(2))


def test_without_torchrun_fit_runs_alone(monkeypatch):
    import perceptlab.distributed as ddp

    monkeypatch.delenv("WORLD_SIZE", raising=False)
    assert ddp.init("cpu") == ddp.Context() and not ddp.context().active
    assert ddp.backend_for("cuda:0") == "nccl" and ddp.backend_for("cpu") == "gloo"
    assert ddp.rank_device(torch.device("cuda"), ddp.Context()) == torch.device("cuda")
    model, opt, _, train, _ = setup()
    with pytest.raises(ValueError, match="distributed=True needs torchrun"):
        fit(model, train, loss_fn=xent, optimizer=opt, epochs=1, distributed=True)
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.delenv("MASTER_ADDR", raising=False)
    with pytest.raises(ValueError, match="RANK is not set: start the processes with torchrun"):
        ddp.init("cpu")


def test_slice_batch_is_strided_and_needs_enough_samples():
    from perceptlab.distributed import slice_batch

    batch = {"x": torch.arange(6.0)[:, None], "y": torch.arange(6), "scalar": torch.tensor(1.0)}
    part = slice_batch(batch, 1, 2)
    assert part["y"].tolist() == [1, 3, 5] and part["x"].shape == (3, 1)
    assert part["scalar"] == 1.0
    with pytest.raises(ValueError, match="cannot be split over 8 processes"):
        slice_batch(batch, 0, 8)
