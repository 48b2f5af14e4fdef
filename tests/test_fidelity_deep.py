"""Equal-frequency classes, the SqueezeNet classifier and its training, batches, augmentation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torchvision

from perceptlab.fidelity.deep.batches import TensorBatches, augment_flow, manoeuvre_labels
from perceptlab.fidelity.deep.classes import EqualFrequencyBins, expected_rate
from perceptlab.fidelity.deep.squeezenet import (
    OdometryErrorSqueezeNet,
    TrainConfig,
    predict_logits,
    train_classifier,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_equal_frequency_bins_balance_training_labels():
    y = np.random.default_rng(0).exponential(0.01, 1600)
    bins = EqualFrequencyBins(16).fit(y)
    assert np.all(bins.counts_ == 100)
    assert np.all(np.diff(bins.edges_) > 0)
    assert np.all(np.diff(bins.representatives_) > 0)
    c = bins.transform(y)
    # each class's representative lies inside the class's edge interval
    lo = np.concatenate([[-np.inf], bins.edges_])
    hi = np.concatenate([bins.edges_, [np.inf]])
    assert np.all((bins.representatives_ >= lo) & (bins.representatives_ < hi))
    np.testing.assert_allclose(bins.inverse_transform(c)[c == 3], np.median(y[c == 3]))
    assert bins.chance_accuracy == 1 / 16
    # monotone: a larger error rate never gets a smaller class
    order = np.argsort(y)
    assert np.all(np.diff(c[order]) >= 0)


def test_equal_frequency_bins_bad_k_and_ties():
    for bad in (2, 129, 3.5, True):
        with pytest.raises(ValueError, match="'n_bins'"):
            EqualFrequencyBins(bad)
    with pytest.raises(ValueError, match="at least 8"):
        EqualFrequencyBins(8).fit(np.arange(5.0))
    y = np.concatenate([np.zeros(500), np.linspace(0.1, 1, 500)])
    bins = EqualFrequencyBins(4).fit(y)
    assert bins.counts_.sum() == 1000 and np.isfinite(bins.representatives_).all()
    with pytest.raises(ValueError, match="class indices"):
        bins.inverse_transform([4])
    p = np.eye(4)[[0, 3]]
    np.testing.assert_allclose(
        expected_rate(p, bins.representatives_), bins.representatives_[[0, 3]]
    )


def test_squeezenet_matches_torchvision_but_two_channels_and_free_logits():
    torch.manual_seed(0)
    m = OdometryErrorSqueezeNet(n_bins=16)
    x = torch.randn(5, 2, 48, 64)
    assert m.features(x).shape == (5, 512, 2, 3)  # 512 x 3 x 2 before the classifier
    out = m(x)
    assert out.shape == (5, 16)
    assert (out < 0).any(), "logits look clipped at zero"
    assert m.embed(x).shape == (5, 512)
    ref = torchvision.models.squeezenet1_1(weights=None, num_classes=16)
    n_ref = sum(p.numel() for p in ref.parameters())
    n_ours = sum(p.numel() for p in m.parameters())
    assert n_ref - n_ours == 64 * 3 * 3  # one input channel fewer in the first conv only
    with pytest.raises(ValueError, match="'dropout'"):
        OdometryErrorSqueezeNet(dropout=1.0)


def _toy(n=96, k=3, seed=0):
    """Flows whose mean horizontal speed is the class: learnable in a few steps."""
    g = torch.Generator().manual_seed(seed)
    c = torch.randint(0, k, (n,), generator=g)
    x = 0.3 * torch.randn(n, 2, 24, 32, generator=g)
    x[:, 0] += (c.float() - 1.0)[:, None, None] * 2.0
    return x.numpy(), c.numpy()


def test_train_classifier_learns_and_logs_history():
    x, c = _toy()
    torch.manual_seed(0)
    m = OdometryErrorSqueezeNet(n_bins=3)
    cfg = TrainConfig(iterations=60, eval_every=30, batch_size=32, lr=2e-3)
    res = train_classifier(m, x, c, x[:48], c[:48], config=cfg, progress=False)
    assert [h["iteration"] for h in res.history] == [30, 60]
    assert {
        "train_loss",
        "batch_accuracy",
        "train_accuracy",
        "val_accuracy",
        "val_loss",
        "lr",
    } <= set(res.history[-1])
    assert res.history[-1]["train_accuracy"] > 0.8
    assert (predict_logits(m, x).argmax(1) == c).mean() > 0.8


def test_lr_schedule_decays_every_decay_every_iterations():
    x, c = _toy(n=16)
    torch.manual_seed(0)
    cfg = TrainConfig(
        iterations=6, eval_every=2, batch_size=8, lr=1e-3, lr_decay=0.5, decay_every=2
    )
    res = train_classifier(OdometryErrorSqueezeNet(3), x, c, x, c, config=cfg, progress=False)
    np.testing.assert_allclose([h["lr"] for h in res.history], [1e-3, 5e-4, 2.5e-4])


def _run(ckpt, iterations, cfg_kw, seed=0, groups=None):
    x, c = _toy(n=48)
    torch.manual_seed(seed)
    m = OdometryErrorSqueezeNet(3, dropout=0.2)
    cfg = TrainConfig(
        iterations=iterations,
        eval_every=2,
        batch_size=16,
        augment=True,
        weight_decay=1e-4,
        **cfg_kw,
    )
    return train_classifier(
        m,
        x,
        c,
        x[:16],
        c[:16],
        config=cfg,
        checkpoint_dir=ckpt,
        seed=seed,
        progress=False,
        groups=groups,
    )


def test_interrupted_training_resumes_to_the_same_weights(tmp_path):
    groups = np.arange(48) % 3
    full = _run(None, 6, {}, groups=groups)
    _run(tmp_path, 2, {}, groups=groups)  # "interrupted" after the first evaluation
    resumed = _run(tmp_path, 6, {}, groups=groups)
    assert resumed.resumed_from == 0
    for k, v in full.best_state.items():
        torch.testing.assert_close(resumed.best_state[k], v, msg=k)
    assert [h["train_loss"] for h in resumed.history] == [h["train_loss"] for h in full.history]


def test_same_seed_same_history_other_seed_differs():
    a, b, d = _run(None, 2, {}), _run(None, 2, {}), _run(None, 2, {}, seed=1)
    assert a.history[0]["train_loss"] == b.history[0]["train_loss"]
    assert a.history[0]["train_loss"] != d.history[0]["train_loss"]


def test_bad_train_config_names_the_parameter():
    with pytest.raises(ValueError, match="'batch_size'"):
        TrainConfig(batch_size=0)
    with pytest.raises(ValueError, match="'iterations'"):
        TrainConfig(iterations=2.5)


def test_tensor_batches_plain_and_manoeuvre_balanced():
    x = torch.arange(30)
    plain = list(TensorBatches(x, x, 10, seed=0))
    assert len(plain) == 3
    assert sorted(torch.cat([b[0] for b in plain]).tolist()) == list(range(30))
    groups = np.array([0] * 24 + [1] * 3 + [2] * 3)  # a rare manoeuvre must still show up
    for xb, _ in TensorBatches(x, x, 9, seed=0, groups=groups):
        g = groups[xb.numpy()]
        assert np.bincount(g, minlength=3).tolist() == [3, 3, 3]
    with pytest.raises(ValueError, match="'batch_size'"):
        TensorBatches(x, x, 0)


def test_manoeuvre_labels_find_turns_and_accelerations():
    n = 90
    gyro, acc = np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1))
    gyro[:, 2] = np.linspace(0, 0.01, n)
    acc[:, 0] = np.linspace(0, 0.01, n)
    gyro[10:20, 2] = 1.0  # a turn
    acc[40:50, 0] = 2.0  # a push forward
    lab = manoeuvre_labels(gyro, acc, quantile=0.85)
    assert np.all(lab[10:20] == 1) and np.all(lab[40:50] == 2)
    assert np.mean(lab == 0) > 0.6
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        manoeuvre_labels(gyro[:, :2], acc)


def test_augment_flow_mirrors_negate_the_flow_component():
    x = torch.zeros(200, 2, 4, 6)
    x[:, 0, :, :3] = 1.0  # rightward motion in the left half
    g = torch.Generator().manual_seed(0)
    y = augment_flow(x, g, gain=(1.0, 1.0), noise=0.0)
    mirrored = y[:, 0, 0, 5] != 0  # the moving half is now on the right ...
    assert 40 < int(mirrored.sum()) < 160
    assert torch.all(y[mirrored, 0, 0, 5] == -1.0)  # ... and moves left
    assert torch.all(y[~mirrored, 0, 0, 0] == 1.0)
    z = augment_flow(x, torch.Generator().manual_seed(0), flow=False, gain=(1, 1), noise=0)
    assert torch.all(z >= 0)
