import pytest
import torch

from perceptlab import accel
from perceptlab.train import fit

AMX = "processor: 0\nflags\t\t: fpu sse avx512f avx512_bf16 amx_bf16 amx_tile\n"
AVX = "processor: 0\nflags\t\t: fpu sse avx512f avx512_bf16\n"
OLD = "processor: 0\nflags\t\t: fpu sse avx2\n"


def test_cpu_feature_detection_reads_the_flags_line():
    assert accel.cpu_bf16_support(AMX) == "amx_bf16"
    assert accel.cpu_bf16_support(AVX) == "avx512_bf16"
    assert accel.cpu_bf16_support(OLD) is None
    assert accel.cpu_bf16_support("") is None


def test_resolve_auto_falls_back_to_fp32_without_bf16(monkeypatch):
    monkeypatch.delenv("PERCEPTLAB_PRECISION", raising=False)
    monkeypatch.setattr(accel, "cpu_bf16_support", lambda: None)
    fp = accel.resolve("auto", device="cpu")
    assert fp.precision == "fp32" and "without" in fp.reason
    monkeypatch.setattr(accel, "cpu_bf16_support", lambda: "amx_bf16")
    fp = accel.resolve("auto", device="cpu")
    assert fp.precision == "bf16" and "amx_bf16" in fp.reason


def test_environment_override_and_bad_values(monkeypatch):
    monkeypatch.setenv("PERCEPTLAB_PRECISION", "fp32")
    monkeypatch.setattr(accel, "cpu_bf16_support", lambda: "amx_bf16")
    assert accel.resolve("auto").precision == "fp32"
    monkeypatch.setenv("PERCEPTLAB_PRECISION", "int4")
    with pytest.raises(ValueError, match="PERCEPTLAB_PRECISION"):
        accel.resolve("auto")
    with pytest.raises(ValueError, match="precision"):
        accel.FastPath(precision="half")
    with pytest.raises(ValueError, match="CUDA"):
        accel.FastPath(precision="fp16", device_type="cpu")
    with pytest.raises(ValueError, match="channels_last"):
        accel.resolve("fp32", channels_last="yes")


def test_channels_last_auto_follows_the_model():
    conv = torch.nn.Sequential(torch.nn.Conv2d(1, 4, 3), torch.nn.ReLU())
    mlp = torch.nn.Linear(3, 2)
    assert accel.resolve("fp32", model=conv).channels_last
    assert not accel.resolve("fp32", model=mlp).channels_last


def test_bf16_outputs_stay_close_to_fp32():
    torch.manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Conv2d(1, 8, 3, padding=1),
        torch.nn.ReLU(),
        torch.nn.Flatten(),
        torch.nn.Linear(8 * 16 * 16, 5),
    )
    x = torch.randn(4, 1, 16, 16)
    fast = accel.FastPath("bf16", channels_last=True, reason="test")
    err = accel.output_parity(net, x, fast)
    assert 0 < err < 0.05  # bf16 has an 8-bit mantissa: about 0.4 % per rounding
    assert accel.output_parity(net, x, accel.FP32) == 0.0


def test_fit_trains_under_bf16_autocast():
    torch.manual_seed(0)
    x = torch.randn(64, 1, 8, 8)
    y = (x.mean(dim=(1, 2, 3)) > 0).long()
    batches = [(x[i : i + 16], y[i : i + 16]) for i in range(0, 64, 16)]
    net = torch.nn.Sequential(
        torch.nn.Conv2d(1, 4, 3, padding=1), torch.nn.Flatten(), torch.nn.Linear(256, 2)
    )
    dtypes = []

    def loss_fn(model, batch, device):
        xb, yb = batch
        out = model(xb)
        dtypes.append(out.dtype)
        return torch.nn.functional.cross_entropy(out, yb)

    fast = accel.FastPath("bf16", channels_last=True, reason="test")
    res = fit(
        net,
        batches,
        loss_fn=loss_fn,
        epochs=6,
        progress=False,
        fast=fast,
        optimizer=torch.optim.Adam(net.parameters(), lr=0.01),
    )
    assert dtypes[0] == torch.bfloat16
    assert net[0].weight.dtype == torch.float32  # autocast leaves the weights in fp32
    assert res.history[-1]["train_loss"] < 0.7 * res.history[0]["train_loss"]
    with pytest.raises(ValueError, match="compile"):
        fit(
            net,
            batches,
            loss_fn=loss_fn,
            epochs=1,
            progress=False,
            optimizer=torch.optim.Adam(net.parameters()),
            fast=accel.FastPath(compile=True),
        )
