"""The person networks of paper 000, section V-A and Figure 4.

One shared backbone turns a depth patch (N, 1, H, W) into a feature vector; small heads
answer the three tasks from it in the same forward pass:

- ``person``: 2 logits (non-person, person), one linear layer (Fig. 4b);
- ``posture``: 3 logits (standing, squatting, sitting), one linear layer;
- ``orientation``: linear - ReLU - dropout - linear to 2 values, normalised to unit
  length, read as (cos theta, sin theta) of the upper body orientation.

Every linear layer has dropout in front of it, which is what makes the dropout-sampling
uncertainty of section III possible (:func:`perceptlab.person.evaluation.dropout_sampling`).
DONet (Fig. 4a) keeps its own 512-unit layer in the shared part and puts one linear
layer per task on top of it. The torchvision backbones are built with ``weights=None``
and their first convolution swapped for a one-channel one (depth only).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
import torchvision
from torch import nn

TASKS = ("person", "posture", "orientation")
N_OUTPUTS = {"person": 2, "posture": 3, "orientation": 2}


class BackboneSpec(NamedTuple):
    """A backbone of Table I: our name, the paper's name, the input size (H, W) it used."""

    name: str
    paper_name: str
    input_size: tuple[int, int]


# DONet's 126x48 is from the reference implementation of [5]; the paper states 224x224
# for MobileNetV2 0.25 (section V-E) and we use the same for the other torchvision nets.
BACKBONES: tuple[BackboneSpec, ...] = (
    BackboneSpec("donet", "DONet", (126, 48)),
    BackboneSpec("mobilenet_v2_0.25", "MobileNetV2 0.25", (224, 224)),
    BackboneSpec("mobilenet_v2_1.0", "MobileNetV2 1.0", (224, 224)),
    BackboneSpec("efficientnet_b0", "EfficientNet B0", (224, 224)),
    BackboneSpec("resnet18", "ResNet18", (224, 224)),
    BackboneSpec("resnet34", "ResNet34", (224, 224)),
    BackboneSpec("resnet50", "ResNet50", (224, 224)),
    BackboneSpec("resnext50", "ResNeXt50", (224, 224)),
)
INPUT_SIZES = {b.name: b.input_size for b in BACKBONES}


def _conv_bn(c_in: int, c_out: int, padding: int) -> list[nn.Module]:
    return [
        nn.Conv2d(c_in, c_out, 3, padding=padding, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    ]


class DONet(nn.Module):
    """Deep Orientation Network backbone (paper 000 Fig. 4a, after its reference [5]).

    Input (N, 1, 126, 48). Three padded 3x3 convolutions of 24 channels, 3x2 max
    pooling, three of 48, 3x2 pooling, two unpadded 3x3 of 64, 2x2 pooling (-> 64x5x4 =
    1280 values), dropout, a 512-unit layer with ReLU. Output (N, 512). With three
    heads the whole net has about 0.8 M parameters, as in the paper.
    """

    out_features = 512

    def __init__(self, dropout: float = 0.2):
        super().__init__()
        layers = _conv_bn(1, 24, 1) + _conv_bn(24, 24, 1) + _conv_bn(24, 24, 1)
        layers += [nn.MaxPool2d((3, 2))]
        layers += _conv_bn(24, 48, 1) + _conv_bn(48, 48, 1) + _conv_bn(48, 48, 1)
        layers += [nn.MaxPool2d((3, 2))]
        layers += _conv_bn(48, 64, 0) + _conv_bn(64, 64, 0) + [nn.MaxPool2d(2)]
        self.features = nn.Sequential(*layers)
        self.fc = nn.Sequential(
            nn.Flatten(), nn.Dropout(dropout), nn.LazyLinear(512), nn.ReLU(inplace=True)
        )
        # materialise the lazy layer at the paper's input size (1280 inputs there)
        with torch.no_grad():
            self.fc(self.features(torch.zeros(1, 1, 126, 48)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.features(x))


def _one_channel(conv: nn.Conv2d) -> nn.Conv2d:
    """The same convolution with a single (depth) input channel."""
    return nn.Conv2d(
        1,
        conv.out_channels,
        conv.kernel_size,
        conv.stride,
        conv.padding,
        conv.dilation,
        conv.groups,
        conv.bias is not None,
    )


class _TorchvisionBackbone(nn.Module):
    """A torchvision classifier cut before its classifier: conv features + global average pool."""

    def __init__(self, name: str):
        super().__init__()
        tv = torchvision.models
        if name.startswith("mobilenet_v2"):
            net = tv.mobilenet_v2(weights=None, width_mult=float(name.rsplit("_", 1)[1]))
            net.features[0][0] = _one_channel(net.features[0][0])
            self.body, self.out_features = net.features, net.last_channel
        elif name == "efficientnet_b0":
            net = tv.efficientnet_b0(weights=None)
            net.features[0][0] = _one_channel(net.features[0][0])
            self.body, self.out_features = net.features, net.classifier[1].in_features
        elif name in ("resnet18", "resnet34", "resnet50", "resnext50"):
            net = (
                tv.resnext50_32x4d(weights=None)
                if name == "resnext50"
                else getattr(tv, name)(weights=None)
            )
            net.conv1 = _one_channel(net.conv1)
            self.out_features = net.fc.in_features
            net.fc = nn.Identity()
            net.avgpool = nn.Identity()
            self.body = nn.Sequential(*list(net.children())[:-2])
        else:
            raise ValueError(f"unknown backbone {name!r}; choose from {list(INPUT_SIZES)}")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.flatten(F.adaptive_avg_pool2d(self.body(x), 1), 1)


class PersonNet(nn.Module):
    """Backbone plus task heads; ``forward`` returns ``{task: output}`` for its ``tasks``.

    ``person`` (N, 2) and ``posture`` (N, 3) are logits; ``orientation`` (N, 2) is a unit
    vector (cos, sin). ``orientation_hidden`` is the width of the orientation head's
    extra layer (Fig. 4b; DONet has none, its shared 512-unit layer plays that part).
    """

    def __init__(
        self,
        backbone: nn.Module,
        feat_dim: int,
        tasks=TASKS,
        *,
        dropout: float = 0.2,
        orientation_hidden: int | None = 512,
    ):
        super().__init__()
        tasks = tuple(tasks)
        bad = [t for t in tasks if t not in TASKS]
        if not tasks or bad:
            raise ValueError(f"tasks must be a non-empty subset of {TASKS}, got {tasks}")
        self.tasks = tasks
        self.backbone = backbone
        heads = {}
        for t in tasks:
            if t == "orientation" and orientation_hidden:
                heads[t] = nn.Sequential(
                    nn.Dropout(dropout),
                    nn.Linear(feat_dim, orientation_hidden),
                    nn.ReLU(inplace=True),
                    nn.Dropout(dropout),
                    nn.Linear(orientation_hidden, 2),
                )
            else:
                heads[t] = nn.Sequential(nn.Dropout(dropout), nn.Linear(feat_dim, N_OUTPUTS[t]))
        self.heads = nn.ModuleDict(heads)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        f = self.backbone(x)
        out = {t: head(f) for t, head in self.heads.items()}
        if "orientation" in out:
            out["orientation"] = F.normalize(out["orientation"], dim=1, eps=1e-6)
        return out

    def shared_parameters(self) -> list[nn.Parameter]:
        """The backbone's parameters: what GradNorm and gradient-surgery methods balance."""
        return [p for p in self.backbone.parameters() if p.requires_grad]


def build_person_net(backbone: str, tasks=TASKS, *, dropout: float = 0.2) -> PersonNet:
    """A :class:`PersonNet` with the named backbone (one of ``INPUT_SIZES``), random weights.

    DONet expects (N, 1, 126, 48) patches; the torchvision backbones accept any size
    (the paper used 224x224, ``INPUT_SIZES``), thanks to their global average pooling.
    """
    if backbone == "donet":
        # DONet's heads: a single linear layer each, dropout 0.5 before them as in [5]
        return PersonNet(
            DONet(dropout), DONet.out_features, tasks, dropout=0.5, orientation_hidden=None
        )
    bb = _TorchvisionBackbone(backbone)
    return PersonNet(bb, bb.out_features, tasks, dropout=dropout)
