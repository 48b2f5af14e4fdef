"""perceptlab.weighting on toy problems whose gradients are known in closed form.

Toy: shared parameter theta (2,), task losses L_i = a_i . theta + b_i (linear, so the
gradient of task i w.r.t. theta is exactly a_i), plus a task-specific scalar head h_i
entering as L_i + h_i^2 so the head gradient is 2 h_i (times the task weight).
"""

import numpy as np
import pytest
import torch

from perceptlab.weighting import (
    METHODS,
    cagrad,
    dwa_weights,
    graddrop,
    gradnorm_weight_grad,
    gradvac,
    make_weighting,
    pcgrad,
    weighting_step_fn,
)


def toy(a, b=(3.0, 5.0), heads=(1.0, 2.0)):
    theta = torch.nn.Parameter(torch.zeros(len(a[0]), dtype=torch.float64))
    hs = [torch.nn.Parameter(torch.tensor(h, dtype=torch.float64)) for h in heads]
    A = torch.tensor(np.asarray(a), dtype=torch.float64)
    losses = [A[i] @ theta + b[i] + hs[i] ** 2 for i in range(len(a))]
    return theta, hs, losses


def test_methods_listed_and_unknown_rejected():
    assert set(METHODS) == {"equal", "fixed", "dwa", "gls", "rlw", "uncertainty", "gradnorm",
                            "cagrad", "graddrop", "gradvac", "pcgrad"}  # fmt: skip
    with pytest.raises(ValueError, match="unknown weighting"):
        make_weighting("nope", 2)
    with pytest.raises(ValueError, match="weights"):
        make_weighting("fixed", 2)
    with pytest.raises(ValueError, match="does not take"):
        make_weighting("pcgrad", 2, c=0.3)


def test_equal_weights_sum_gradients_and_heads_get_own():
    theta, hs, losses = toy([[1.0, 0.0], [-1.0, 1.0]])
    w = make_weighting("equal", 2).backward(losses, [theta])
    np.testing.assert_allclose(w, [1, 1])
    np.testing.assert_allclose(theta.grad.numpy(), [0.0, 1.0])
    assert hs[0].grad.item() == pytest.approx(2.0) and hs[1].grad.item() == pytest.approx(4.0)


def test_fixed_weights_scale_each_task():
    theta, hs, losses = toy([[1.0, 0.0], [-1.0, 1.0]])
    make_weighting("fixed", 2, weights=[2.0, 0.5]).backward(losses, [theta])
    np.testing.assert_allclose(theta.grad.numpy(), [2.0 - 0.5, 0.5])
    assert hs[1].grad.item() == pytest.approx(0.5 * 4.0)


def test_pcgrad_removes_exactly_the_conflicting_component():
    g1, g2 = np.array([1.0, 0.0]), np.array([-1.0, 1.0])
    theta, hs, losses = toy([g1, g2])
    make_weighting("pcgrad", 2).backward(losses, [theta])
    p1 = g1 - (g1 @ g2) / (g2 @ g2) * g2  # (0.5, 0.5), orthogonal to g2
    p2 = g2 - (g2 @ g1) / (g1 @ g1) * g1  # (0, 1), orthogonal to g1
    assert p1 @ g2 == pytest.approx(0) and p2 @ g1 == pytest.approx(0)
    np.testing.assert_allclose(theta.grad.numpy(), p1 + p2)
    assert hs[0].grad.item() == pytest.approx(2.0)  # heads untouched by the surgery
    # no conflict: plain sum
    G = torch.tensor([[1.0, 0.5], [0.2, 1.0]])
    torch.testing.assert_close(pcgrad(G), G.sum(0))


def test_gradvac_with_zero_targets_is_pcgrad_then_targets_move():
    G = torch.tensor([[1.0, 0.0], [-1.0, 1.0]], dtype=torch.float64)
    g, t = gradvac(G, torch.zeros(2, 2, dtype=torch.float64), beta=0.5)
    torch.testing.assert_close(g, pcgrad(G))
    cos = -1 / np.sqrt(2)
    assert t[0, 1].item() == pytest.approx(0.5 * cos) and t[1, 0].item() == pytest.approx(0.5 * cos)
    # positive target: the updated g_i has exactly that cosine with g_j
    g0 = torch.tensor([[1.0, 0.0], [0.0, 1.0]], dtype=torch.float64)
    targets = torch.tensor([[0.0, 0.5], [0.0, 0.0]], dtype=torch.float64)
    out, _ = gradvac(g0, targets, beta=0.0, order=[[1], []])
    gi = out - g0[1]
    assert float(gi @ g0[1] / gi.norm()) == pytest.approx(0.5)
    assert gi.norm().item() > 1.0  # vaccine adds along g_j, never shrinks g_i


def test_cagrad_solves_its_constrained_problem():
    G = torch.tensor([[1.0, 0.0], [-0.8, 0.6]], dtype=torch.float64)
    c = 0.5
    d, w = cagrad(G, c)
    d = d.numpy() / 2  # the module scales by K
    g0 = G.mean(0).numpy()
    assert np.linalg.norm(d - g0) <= c * np.linalg.norm(g0) + 1e-6
    # brute force: the best worst-task improvement within the ball
    ang = np.linspace(0, 2 * np.pi, 20000)
    cand = g0 + c * np.linalg.norm(g0) * np.stack([np.cos(ang), np.sin(ang)], 1)
    best = (cand @ G.numpy().T).min(1).max()
    ours = (G.numpy() @ d).min()
    assert best - 1e-9 <= ours <= best + 1e-4  # the grid is a lower bound on the optimum
    np.testing.assert_allclose(w @ G.numpy(), 2 * d, atol=1e-9)
    d0, _ = cagrad(G, 0.0)
    torch.testing.assert_close(d0, G.sum(0))


def test_graddrop_keeps_agreeing_signs_and_drops_with_sign_purity():
    G = torch.tensor([[1.0, 2.0], [3.0, -2.0]])
    u = torch.tensor([0.99, 0.3])  # element 0 agrees: always kept
    g = graddrop(G, u)
    assert g[0].item() == pytest.approx(4.0)
    # element 1: P = 0.5 -> u = 0.3 < P keeps the positive part only
    assert g[1].item() == pytest.approx(2.0)
    # frequency of keeping the positive gradient equals P = (1 + sum/sum|.|)/2 = 0.25
    G2 = torch.tensor([[1.0], [-3.0]])
    gen = torch.Generator().manual_seed(0)
    kept = [graddrop(G2, torch.rand(1, generator=gen)).item() for _ in range(4000)]
    assert np.mean(np.isclose(kept, 1.0)) == pytest.approx(0.25, abs=0.03)
    assert set(np.round(kept, 6)) == {1.0, -3.0}


def test_graddrop_module_is_seeded():
    grads = []
    for _ in range(2):
        theta, _, losses = toy([[1.0, -2.0], [-3.0, 1.0]])
        make_weighting("graddrop", 2, seed=3).backward(losses, [theta])
        grads.append(theta.grad.clone())
    torch.testing.assert_close(grads[0], grads[1])


def test_dwa_formula_and_epoch_rollover():
    w = dwa_weights([0.5, 2.0], [1.0, 1.0], T=2.0)
    e = np.exp(np.array([0.5, 2.0]) / 2)
    np.testing.assert_allclose(w, 2 * e / e.sum())
    m = make_weighting("dwa", 2)
    for epoch, (l1, l2) in enumerate([(1.0, 1.0), (0.5, 2.0), (0.5, 2.0)]):
        theta, _, losses = toy([[1.0, 0.0], [0.0, 1.0]], b=(l1, l2), heads=(0.0, 0.0))
        used = m.backward(losses, [theta], epoch=epoch)
        if epoch < 2:
            np.testing.assert_allclose(used, [1, 1])  # no history yet
    np.testing.assert_allclose(used, w)
    np.testing.assert_allclose(theta.grad.numpy(), w)
    # state travels in state_dict (checkpoint/resume)
    m2 = make_weighting("dwa", 2)
    m2.load_state_dict(m.state_dict())
    torch.testing.assert_close(m2.epoch_means, m.epoch_means)


def test_gls_is_geometric_mean():
    theta, _, losses = toy([[1.0, 0.0], [0.0, 1.0]], b=(2.0, 8.0), heads=(0.0, 0.0))
    w = make_weighting("gls", 2).backward(losses, [theta])
    total = np.sqrt(2.0 * 8.0)
    np.testing.assert_allclose(w, [total / (2 * 2.0), total / (2 * 8.0)])
    np.testing.assert_allclose(theta.grad.numpy(), w)


def test_rlw_weights_softmax_seeded():
    a = make_weighting("rlw", 3, seed=1)
    b = make_weighting("rlw", 3, seed=1)
    ws = []
    for m in (a, b):
        theta, _, losses = toy([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], b=(1, 1, 1), heads=(0, 0, 0))
        ws.append(m.backward(losses, [theta]))
        w = ws[-1]
        np.testing.assert_allclose(theta.grad.numpy(), [w[0] + w[2], w[1] + w[2]], rtol=1e-6)
    np.testing.assert_allclose(ws[0], ws[1])
    assert ws[0].sum() == pytest.approx(1.0) and (ws[0] > 0).all()
    theta, _, losses = toy([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], b=(1, 1, 1), heads=(0, 0, 0))
    assert not np.allclose(a.backward(losses, [theta]), ws[0])  # a new draw each step


def test_uncertainty_log_variances_learn_log_of_losses():
    m = make_weighting("uncertainty", 2)
    assert len(list(m.parameters())) == 1
    opt = torch.optim.Adam(m.parameters(), lr=0.05)
    for _ in range(1500):
        opt.zero_grad()
        losses = [torch.tensor(4.0), torch.tensor(0.25)]
        m.backward(losses, [])
        opt.step()
    # d/ds (L e^-s / 2 + s / 2) = 0 at s = log L
    np.testing.assert_allclose(m.log_vars.detach().numpy(), np.log([4.0, 0.25]), atol=1e-2)


def test_gradnorm_moves_weights_towards_equal_gradient_norms():
    g = gradnorm_weight_grad(np.array([3.0, 1.0]), np.ones(2), np.ones(2), alpha=1.5)
    np.testing.assert_allclose(g, [3.0, -1.0])
    m = make_weighting("gradnorm", 2, alpha=1.5)
    opt = torch.optim.SGD(m.parameters(), lr=0.05)
    gaps = []
    for _ in range(10):
        opt.zero_grad()
        theta, _, losses = toy([[3.0, 0.0], [0.0, 1.0]], b=(1.0, 1.0), heads=(0.0, 0.0))
        w = m.backward(losses, [theta])
        gaps.append(abs(w[0] * 3.0 - w[1] * 1.0))
        np.testing.assert_allclose(theta.grad.numpy(), [3.0 * w[0], w[1]])
        opt.step()
    assert gaps[-1] < gaps[0] / 2
    assert w.sum() == pytest.approx(2.0)
    assert w[0] < 1.0 < w[1]


def test_gradient_methods_respect_existing_grads_and_unused_params():
    theta, hs, losses = toy([[1.0, 0.0], [-1.0, 1.0]])
    unused = torch.nn.Parameter(torch.zeros(3))
    theta.grad = torch.ones(2, dtype=torch.float64)
    make_weighting("pcgrad", 2).backward(losses, [theta, unused])
    np.testing.assert_allclose(theta.grad.numpy(), [1.5, 2.5])
    assert unused.grad is None


def test_bad_losses_rejected():
    m = make_weighting("equal", 2)
    with pytest.raises(ValueError, match="expected 2 losses"):
        m.backward([torch.tensor(1.0)], [])
    with pytest.raises(FloatingPointError, match="loss 1"):
        m.backward([torch.tensor(1.0), torch.tensor(float("nan"))], [])
    with pytest.raises(ValueError, match="positive"):
        make_weighting("gls", 2).backward([torch.tensor(1.0), torch.tensor(0.0)], [])


@pytest.mark.parametrize("name", METHODS)
def test_every_method_trains_a_two_head_net_with_fit(name, tmp_path):
    from perceptlab.train import fit

    torch.manual_seed(0)
    x = torch.randn(64, 4)
    y1, y2 = x @ torch.tensor([1.0, -1, 0, 2]), x @ torch.tensor([0.5, 1, -1, 0])
    net = torch.nn.ModuleDict({"trunk": torch.nn.Linear(4, 8), "h1": torch.nn.Linear(8, 1),
                               "h2": torch.nn.Linear(8, 1)})  # fmt: skip
    hyper = {"weights": [1.0, 0.5]} if name == "fixed" else {}
    net["weighting"] = make_weighting(name, 2, **hyper)
    loader = torch.utils.data.DataLoader(list(zip(x, y1, y2)), batch_size=16)

    def losses(model, batch, device):
        xb, a, b = batch
        z = model["trunk"](xb)
        return [((model["h1"](z).squeeze(1) - a) ** 2).mean(),
                ((model["h2"](z).squeeze(1) - b) ** 2).mean()]  # fmt: skip

    step = weighting_step_fn(net["weighting"], losses, lambda m: m["trunk"].parameters())
    res = fit(net, loader, loss_fn=None, step_fn=step, epochs=4, progress=False,
              optimizer=torch.optim.Adam(net.parameters(), lr=0.02))  # fmt: skip
    h = res.history
    assert h[-1]["train_loss"] < h[0]["train_loss"]
    assert {"loss_0", "weight_1"} <= set(h[-1])
