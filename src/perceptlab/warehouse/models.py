"""Networks of paper 001 sections 3.3-3.5, sized for a CPU: a shared MobileNetV3-Small
backbone (torchvision, ``weights=None``) with a keypoint-heatmap head and a free-space
(LR-ASPP) head.

The paper uses YOLOv8-L (backbone up to the last C2f layer, a pose head and a seg head).
Here the same split is kept with a network a laptop CPU can train in minutes:

* :class:`KeypointNet`   single-task 2D keypoints: backbone + :class:`KeypointHead`;
* :class:`FreeSpaceNet`  single-task free-space segmentation: backbone + LR-ASPP head;
* :class:`MultiTaskNet`  one backbone, both heads (one backbone pass serves both tasks).

Persons are given as boxes (the detector part of YOLOv8-pose is not rebuilt): the
keypoint head pools each box from the shared feature maps with RoIAlign (Mask R-CNN's
keypoint head, He et al. 2017) and predicts 17 heatmaps per person.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torchvision.models import mobilenet_v3_small
from torchvision.models.segmentation.lraspp import LRASPPHead
from torchvision.ops import roi_align

HEATMAP_SIZE = (24, 16)  # rows, cols of a person's heatmaps (a standing person is tall)


class Backbone(nn.Module):
    """MobileNetV3-Small features, returning the stride-4, -8 and -32 maps.

    forward(x (B, 3, H, W) in [0, 1]) -> dict s4 (B, 16, H/4, W/4), s8 (B, 24, H/8, W/8),
    s32 (B, 576, H/32, W/32).
    """

    def __init__(self):
        super().__init__()
        f = mobilenet_v3_small(weights=None).features
        for m in f.modules():  # torchvision's 0.01 leaves running stats unset after a short run
            if isinstance(m, nn.BatchNorm2d):
                m.momentum = 0.1
        self.stem, self.mid, self.deep = f[:2], f[2:4], f[4:]
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))

    def forward(self, x):
        s4 = self.stem((x - self.mean) / self.std)
        s8 = self.mid(s4)
        return {"s4": s4, "s8": s8, "s32": self.deep(s8)}


class FreeSpaceHead(nn.Module):
    """LR-ASPP (Howard et al. 2019) on the s8 and s32 maps -> 2-class logits at input size."""

    def __init__(self, n_classes: int = 2, inter_channels: int = 64):
        super().__init__()
        self.head = LRASPPHead(24, 576, n_classes, inter_channels)

    def forward(self, feats, size):
        out = self.head({"low": feats["s8"], "high": feats["s32"]})
        return F.interpolate(out, size=size, mode="bilinear", align_corners=False)


class KeypointHead(nn.Module):
    """Per-person heatmaps from RoIAlign over fused s4 / s8 / s32 features.

    forward(feats, boxes: list of (n_i, 4) tensors in input pixels, image_size)
    -> logits (sum n_i, 34, *HEATMAP_SIZE): 17 location heatmaps (a softmax over the map
    gives the keypoint's position, integral regression after Sun et al. 2018, which
    learns from far fewer steps than Gaussian-target heatmaps) and 17 presence maps
    (their spatial maximum is the logit of the keypoint's confidence).
    """

    def __init__(self, n_keypoints: int = 17, width: int = 32):
        super().__init__()
        self.reduce = nn.Conv2d(576, 32, 1)
        # 1x1 fusion on the whole s4 map is cheap; the 3x3 convs run on the small RoIs only
        self.fuse = nn.Sequential(
            nn.Conv2d(16 + 24 + 32, width, 1), nn.BatchNorm2d(width), nn.ReLU()
        )
        self.convs = nn.Sequential(
            nn.Conv2d(width, width, 3, padding=1),
            nn.BatchNorm2d(width),
            nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=1),
            nn.BatchNorm2d(width),
            nn.ReLU(),
            nn.Conv2d(width, 2 * n_keypoints, 1),
        )

    def forward(self, feats, boxes, image_size=None):
        s4 = feats["s4"]
        size = s4.shape[-2:]
        fused = self.fuse(
            torch.cat(
                [
                    s4,
                    F.interpolate(feats["s8"], size=size, mode="bilinear", align_corners=False),
                    F.interpolate(
                        self.reduce(feats["s32"]), size=size, mode="bilinear", align_corners=False
                    ),
                ],
                1,
            )
        )
        rois = roi_align(
            fused,
            [b.to(fused.dtype) for b in boxes],
            HEATMAP_SIZE,
            spatial_scale=0.25,
            sampling_ratio=2,
            aligned=True,
        )
        return self.convs(rois)


class KeypointNet(nn.Module):
    """Single-task 2D keypoint network: forward(images, boxes) -> heatmap logits."""

    def __init__(self):
        super().__init__()
        self.backbone, self.keypoints = Backbone(), KeypointHead()

    def forward(self, images, boxes):
        return self.keypoints(self.backbone(images), boxes)


class FreeSpaceNet(nn.Module):
    """Single-task free-space network: forward(images) -> (B, 2, H, W) logits (1 = free)."""

    def __init__(self):
        super().__init__()
        self.backbone, self.free_space = Backbone(), FreeSpaceHead()

    def forward(self, images):
        return self.free_space(self.backbone(images), images.shape[-2:])


class MultiTaskNet(nn.Module):
    """Shared backbone with both heads (paper 001 Figure 6A).

    forward(images, boxes) -> (free-space logits, heatmap logits) from one backbone pass;
    ``segment`` and ``keypoint_heatmaps`` run one head each (the alternating batches).
    """

    def __init__(self):
        super().__init__()
        self.backbone = Backbone()
        self.free_space, self.keypoints = FreeSpaceHead(), KeypointHead()

    def segment(self, images):
        return self.free_space(self.backbone(images), images.shape[-2:])

    def keypoint_heatmaps(self, images, boxes):
        return self.keypoints(self.backbone(images), boxes)

    def forward(self, images, boxes):
        f = self.backbone(images)
        return self.free_space(f, images.shape[-2:]), self.keypoints(f, boxes)


def soft_argmax(logits: torch.Tensor) -> torch.Tensor:
    """Expected (x, y) cell coordinates (R, K, 2) under the softmax of heatmaps (R, K, h, w)."""
    R, K, Hh, Wh = logits.shape
    p = torch.softmax(logits.reshape(R, K, -1), -1).reshape(R, K, Hh, Wh)
    xs = torch.arange(Wh, dtype=logits.dtype)
    ys = torch.arange(Hh, dtype=logits.dtype)
    return torch.stack([(p.sum(2) * xs).sum(-1), (p.sum(3) * ys).sum(-1)], -1)


def to_cells(keypoints: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Pixel keypoints (R, K, >=2) -> heatmap cell coordinates (R, K, 2) of their boxes (R, 4)."""
    Hh, Wh = HEATMAP_SIZE
    x0, y0, x1, y1 = boxes.unbind(1)
    gx = (keypoints[..., 0] - x0[:, None]) / (x1 - x0).clamp_min(1e-6)[:, None] * Wh - 0.5
    gy = (keypoints[..., 1] - y0[:, None]) / (y1 - y0).clamp_min(1e-6)[:, None] * Hh - 0.5
    return torch.stack([gx, gy], -1)


def keypoint_head_loss(
    logits: torch.Tensor, keypoints: torch.Tensor, boxes: torch.Tensor, conf_threshold: float = 0.2
) -> torch.Tensor:
    """L1 distance (in heatmap cells) of the soft-argmax positions of the keypoints above
    ``conf_threshold`` confidence, plus the binary cross-entropy of the presence logits
    against "above threshold". logits (R, 34, h, w); keypoints (R, 17, 3); boxes (R, 4)."""
    K = keypoints.shape[1]
    logits = logits.float()  # soft-argmax positions in bf16 would be coarse (8 mantissa bits)
    present = (keypoints[..., 2] > conf_threshold).to(logits.dtype)
    pos = soft_argmax(logits[:, :K])
    l1 = ((pos - to_cells(keypoints, boxes)).abs().sum(-1) * present).sum()
    l1 = l1 / present.sum().clamp_min(1.0)
    vis = logits[:, K:].amax((2, 3))
    return l1 + F.binary_cross_entropy_with_logits(vis, present)


def decode_heatmaps(logits: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Head logits (R, 34, h, w) -> keypoints (R, 17, 3): soft-argmax x, y in the boxes'
    pixel frame and the sigmoid of the presence logit as confidence."""
    K = logits.shape[1] // 2
    Hh, Wh = logits.shape[-2:]
    cell = soft_argmax(logits[:, :K])
    x0, y0, x1, y1 = boxes.unbind(1)
    x = x0[:, None] + (cell[..., 0] + 0.5) / Wh * (x1 - x0)[:, None]
    y = y0[:, None] + (cell[..., 1] + 0.5) / Hh * (y1 - y0)[:, None]
    return torch.stack([x, y, torch.sigmoid(logits[:, K:].amax((2, 3)))], -1)


def example_inputs(name: str, net_size=(160, 120), n_people: int = 1) -> tuple:
    """Positional inputs of one frame for timing a network (notebook 05, Table 4):
    ``name`` in {"keypoints", "free_space", "multi"}; ``net_size`` = (w, h)."""
    w, h = net_size
    x = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(0))
    boxes = [torch.tensor([[0.3 * w, 0.2 * h, 0.45 * w, 0.8 * h]] * n_people)]
    if name == "free_space":
        return (x,)
    if name in ("keypoints", "multi"):
        return (x, boxes)
    raise ValueError(f"name must be 'keypoints', 'free_space' or 'multi', got {name!r}")
