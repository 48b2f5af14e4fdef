"""perceptlab.weights: the torch-cache lookup, the offline message, and no download."""

from __future__ import annotations

import pytest
import torch
import torchvision

from perceptlab import weights


def test_every_network_names_its_torchvision_file():
    assert set(weights.NAMES) == {
        "vgg19",
        "mobilenet_v2",
        "resnet18",
        "resnet34",
        "resnet50",
        "resnext50",
        "efficientnet_b0",
    }
    assert weights.file_name("vgg19") == "vgg19-dcbb9e9d.pth"
    assert weights.file_name("resnet18") == "resnet18-f37072fd.pth"
    assert weights.size_mb("vgg19") > 500 and weights.size_mb("mobilenet_v2") < 20
    with pytest.raises(ValueError, match="unknown pretrained network 'vgg16'"):
        weights.status("vgg16")


def test_status_and_state_dict_from_the_cache(tmp_path):
    st = weights.status("resnet18", tmp_path)
    assert st.kind == "random" and st.path is None and "resnet18-f37072fd.pth" in st.reason
    with pytest.raises(weights.MissingWeights) as err:
        weights.state_dict("resnet18", tmp_path)
    msg = str(err.value)
    assert str(tmp_path / "checkpoints") in msg and "resnet18-f37072fd.pth" in msg
    assert "make weights" in msg
    # a file under torchvision's name in <hub>/checkpoints is found and loaded
    torch.manual_seed(0)
    net = torchvision.models.resnet18(weights=None)
    (tmp_path / "checkpoints").mkdir()
    torch.save(net.state_dict(), tmp_path / "checkpoints" / "resnet18-f37072fd.pth")
    st = weights.status("resnet18", tmp_path)
    assert st.kind == "imagenet" and st.describe()["file"] == "resnet18-f37072fd.pth"
    sd = weights.state_dict("resnet18", tmp_path)
    torch.testing.assert_close(sd["fc.weight"], net.state_dict()["fc.weight"])
    built, st2 = weights.build("resnet18", tmp_path)
    torch.testing.assert_close(built.conv1.weight, net.conv1.weight)
    # random only when asked for
    with pytest.raises(weights.MissingWeights):
        weights.build("mobilenet_v2", tmp_path)
    _, st3 = weights.build("mobilenet_v2", tmp_path, allow_random=True)
    assert st3.kind == "random"


def test_fetch_offline_fails_at_once_naming_files_and_folder(tmp_path):
    with pytest.raises(weights.MissingWeights) as err:
        weights.fetch(["vgg19", "resnet50"], tmp_path, connected=False)
    msg = str(err.value)
    assert "no connection" in msg and f"copy these files into {tmp_path / 'checkpoints'}" in msg
    for f in ("vgg19-dcbb9e9d.pth", "resnet50-0676ba61.pth"):
        assert f in msg
    assert "resnet18" not in msg  # only the missing files that were asked for
    # nothing missing: no network needed
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "resnet18-f37072fd.pth").write_bytes(b"x")
    assert weights.fetch(["resnet18"], tmp_path, connected=False)[0].name.startswith("resnet18")


def test_main_check_and_offline_exit_codes(monkeypatch, capsys):
    monkeypatch.setattr(weights, "online", lambda *a, **k: False)
    monkeypatch.setattr(weights, "path", lambda name, hub_dir=None: None)
    assert weights.main(["--check", "vgg19"]) == 0
    assert "vgg19-dcbb9e9d.pth" in capsys.readouterr().out
    assert weights.main(["vgg19"]) == 2
    err = capsys.readouterr().err
    assert "vgg19-dcbb9e9d.pth" in err and "copy these files into" in err
    with pytest.raises(ValueError, match="unknown"):
        weights.main(["alexnet"])
