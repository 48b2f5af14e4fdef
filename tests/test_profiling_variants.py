import math

import pytest
import torch
from torch import nn

from perceptlab.profiling import variants as pv


class TwoHead(nn.Module):
    """A small conv net with dict outputs, like the person nets (conv body + linear heads)."""

    def __init__(self):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(1, 8, 3, padding=1), nn.ReLU(), nn.AdaptiveAvgPool2d(1), nn.Flatten()
        )
        self.a = nn.Linear(8, 3)
        self.b = nn.Linear(8, 2)

    def forward(self, x):
        f = self.body(x)
        return {"a": self.a(f), "b": self.b(f)}


def test_flatten_outputs_orders_dict_keys_and_casts():
    out = pv.flatten_outputs({"z": torch.ones(2, dtype=torch.bfloat16), "a": (torch.zeros(1),)})
    assert [t.dtype for t in out] == [torch.float32, torch.float32]
    assert [t.numel() for t in out] == [1, 2]  # "a" first
    with pytest.raises(TypeError, match="str"):
        pv.flatten_outputs("nope")


def test_eager_reference_has_contiguous_weights_whatever_the_model_was_trained_in():
    # a net trained on the fast path keeps channels_last weights; eager fp32 is NCHW
    def net():
        return nn.Sequential(
            nn.Conv2d(3, 4, 3), nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(4, 2)
        )

    model = net().to(memory_format=torch.channels_last)
    conv = model[0].weight
    assert conv.is_contiguous(memory_format=torch.channels_last) and not conv.is_contiguous()
    for name in ("eager_fp32", "bf16_autocast", "int8_dynamic_linear"):
        assert pv.make_variant(name, model).model[0].weight.is_contiguous(), name
    assert model[0].weight.is_contiguous(memory_format=torch.channels_last)  # kept
    cl = pv.make_variant("channels_last", net()).model[0].weight
    assert cl.is_contiguous(memory_format=torch.channels_last) and not cl.is_contiguous()


def test_variants_copy_the_model_and_agree_with_eager():
    torch.manual_seed(0)
    model = TwoHead().train()
    x = torch.randn(4, 1, 12, 12)
    with torch.no_grad():
        ref = pv.flatten_outputs(model.eval()(x))
    model.train()
    for name, tol in (
        ("eager_fp32", 1e-6),
        ("channels_last", 1e-5),
        ("int8_dynamic_linear", 0.05),
        ("bf16_autocast", 0.05),
    ):
        runner = pv.make_variant(name, model)
        with torch.no_grad():
            got = pv.flatten_outputs(runner(x))
        assert all(torch.allclose(g, r, atol=tol) for g, r in zip(got, ref)), name
    assert model.training  # the caller's model was not touched
    assert next(model.parameters()).is_contiguous()
    with pytest.raises(ValueError, match="unknown variant"):
        pv.make_variant("fp8", model)


def test_int8_variant_replaces_only_linear_layers():
    runner = pv.make_variant("int8_dynamic_linear", TwoHead())
    mods = list(runner.model.modules())
    assert any(type(m) is nn.Conv2d for m in mods)
    assert not any(type(m) is nn.Linear for m in mods)
    assert (
        sum("quantized" in type(m).__module__ and type(m).__name__ == "Linear" for m in mods) == 2
    )
    with pytest.raises(pv.VariantUnavailable, match="no nn.Linear"):
        pv.make_variant("int8_dynamic_linear", nn.Conv2d(1, 1, 1))


def test_compare_variants_reports_failures_skips_and_metric_change():
    torch.manual_seed(0)
    model = TwoHead()
    x = torch.randn(3, 1, 10, 10)
    calls = []

    def evaluate(runner):
        calls.append(runner)
        out = pv.flatten_outputs(runner(x))
        return {"mean_a": float(out[0].mean())}

    res = pv.compare_variants(
        model,
        x,
        ("channels_last", "fp16_cuda", "torch_compile"),
        warmup=0,
        repeats=2,
        evaluate=evaluate,
        skip={"torch_compile": "too slow for a unit test"},
    )
    assert list(res) == ["eager_fp32", "channels_last", "fp16_cuda", "torch_compile"]
    assert res["torch_compile"] == {"skipped": "too slow for a unit test"}
    if not torch.cuda.is_available():
        assert "CUDA" in res["fp16_cuda"]["failed"]
    eager, cl = res["eager_fp32"], res["channels_last"]
    assert eager["speedup"] == pytest.approx(1.0) and eager["max_abs_diff"] == 0.0
    assert eager["metric_change"] == {"mean_a": 0.0}
    assert math.isfinite(cl["speedup"]) and cl["speedup"] > 0
    assert cl["max_abs_diff"] < 1e-4 and abs(cl["metric_change"]["mean_a"]) < 1e-4
    assert len(calls) == 2  # evaluated once per variant that ran


def test_emulated_bf16_is_timed_but_not_scored(monkeypatch):
    torch.manual_seed(0)
    model, x, calls = TwoHead(), torch.randn(3, 1, 10, 10), []

    def evaluate(runner):
        calls.append(runner)
        return {"mean_a": float(pv.flatten_outputs(runner(x))[0].mean())}

    def run(**kw):
        calls.clear()
        return pv.compare_variants(
            model, x, ("bf16_autocast",), warmup=0, repeats=1, evaluate=evaluate, **kw
        )

    monkeypatch.setattr(pv.accel, "cpu_bf16_support", lambda: None)  # an AVX2-only CPU
    bf = run()["bf16_autocast"]
    assert len(calls) == 1 and bf["metrics"] == {} and "no native bf16" in bf["not_scored"]
    assert bf["speedup"] > 0 and bf["max_abs_diff"] < 0.1
    assert run(score_emulated_bf16=True)["bf16_autocast"]["metrics"] and len(calls) == 2
    monkeypatch.setattr(pv.accel, "cpu_bf16_support", lambda: "amx_bf16")
    bf = run()["bf16_autocast"]
    assert len(calls) == 2 and "not_scored" not in bf and bf["metrics"]


def test_compare_variants_failure_inside_a_variant_is_reported():
    class NoBF16(TwoHead):
        def forward(self, x):
            if torch.is_autocast_enabled("cpu"):
                raise RuntimeError("bf16 kernel missing")
            return super().forward(x)

    res = pv.compare_variants(
        NoBF16(), torch.randn(2, 1, 8, 8), ("bf16_autocast",), warmup=0, repeats=1
    )
    assert res["bf16_autocast"] == {"failed": "RuntimeError: bf16 kernel missing"}


def test_as_module_casts_outputs_and_reaches_inner_layers():
    model = TwoHead()
    runner = pv.make_variant("bf16_autocast", model)
    wrapped = pv.as_module(runner)
    out = wrapped.eval()(torch.randn(2, 1, 8, 8))
    assert set(out) == {"a", "b"} and out["a"].dtype == torch.float32
    assert wrapped.a.out_features == 3  # looked up on the prepared copy
    with pytest.raises(AttributeError):
        _ = pv.as_module(lambda x: x).no_such_layer


def test_same_seed_same_non_timing_results():
    def once():
        torch.manual_seed(0)
        model, x = TwoHead(), torch.randn(3, 1, 8, 8)
        res = pv.compare_variants(
            model,
            x,
            ("channels_last", "int8_dynamic_linear"),
            warmup=0,
            repeats=1,
            evaluate=lambda r: {"s": float(pv.flatten_outputs(r(x))[0].sum())},
        )
        return {v: (r["metrics"], r["max_abs_diff"]) for v, r in res.items()}

    assert once() == once()


def test_fast_path_and_onnxruntime_variants_agree_with_eager():
    torch.manual_seed(0)
    model = TwoHead().eval()
    x = torch.randn(4, 1, 12, 12)
    with torch.no_grad():
        ref = pv.flatten_outputs(model(x))
    runner = pv.make_variant("fast_path", model)
    got = pv.flatten_outputs(runner(x))
    assert all(torch.allclose(g, r, atol=0.05) for g, r in zip(got, ref, strict=True))
    assert "precision" in runner.fast
    try:
        onnx = pv.make_variant("onnxruntime", model, example=x)
    except pv.VariantUnavailable as exc:
        assert "onnx" in str(exc)  # reported with its reason where the package is missing
        return
    got = pv.flatten_outputs(onnx(torch.randn(3, 1, 12, 12)))  # dynamic batch axis
    assert [g.shape[0] for g in got] == [3, 3]
    got = pv.flatten_outputs(onnx(x))
    assert all(torch.allclose(g, r, atol=1e-5) for g, r in zip(got, ref, strict=True))
    with pytest.raises(pv.VariantUnavailable, match="example"):
        pv.make_variant("onnxruntime", model)
