"""ST-GCN, the spatio-temporal graph convolutional network (paper 002, section 4.3, Fig. 4.10).

After Yan et al. (2018). Input ``x`` is (N, C, T, V, M): N samples, C = 3 channels (x, y,
confidence), T frames, V = 18 joints, M people. Each person runs through the blocks on
its own; the class scores come from the features averaged over time, joints and people.
That last mean is what makes the model label a *scene* when M > 1 (the thesis's
finding, section 6): the per-pedestrian alternative feeds each skeleton as its own sample.
"""

from __future__ import annotations

import torch
from torch import nn

from perceptlab.pedestrians.graph import partitions

FULL_CHANNELS = (64, 64, 64, 64, 128, 128, 128, 256, 256, 256)
FULL_STRIDES = (1, 1, 1, 1, 2, 1, 1, 2, 1, 1)
TINY_CHANNELS = (32, 32, 64)
TINY_STRIDES = (1, 2, 1)


class GraphConv(nn.Module):
    """Spatial graph convolution over K adjacency subsets: a 1x1 convolution to K * out
    channels, then ``sum_k sum_v x_k[..., v] A[k, v, w]``. (N, C_in, T, V) -> (N, C_out, T, V)."""

    def __init__(self, in_channels: int, out_channels: int, num_subsets: int):
        super().__init__()
        self.k, self.out_channels = num_subsets, out_channels
        self.conv = nn.Conv2d(in_channels, out_channels * num_subsets, kernel_size=1)

    def forward(self, x: torch.Tensor, A: torch.Tensor) -> torch.Tensor:
        n, _, t, v = x.shape
        x = self.conv(x).view(n, self.k, self.out_channels, t, v)
        return torch.einsum("nkctv,kvw->nctw", x, A)


class STGCNBlock(nn.Module):
    """Graph convolution, then BN-ReLU, a ``temporal_kernel`` x 1 temporal convolution with
    ``stride`` over time, BN and dropout; plus a residual path (identity, or a strided 1x1
    convolution with BN where the shape changes); ReLU at the end."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        num_subsets: int = 3,
        stride: int = 1,
        temporal_kernel: int = 9,
        dropout: float = 0.0,
        residual: bool = True,
    ):
        super().__init__()
        if temporal_kernel % 2 != 1:
            raise ValueError(f"temporal_kernel must be odd, got {temporal_kernel}")
        self.gcn = GraphConv(in_channels, out_channels, num_subsets)
        self.tcn = nn.Sequential(
            nn.BatchNorm2d(out_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(
                out_channels,
                out_channels,
                (temporal_kernel, 1),
                (stride, 1),
                (temporal_kernel // 2, 0),
            ),
            nn.BatchNorm2d(out_channels),
            nn.Dropout(dropout),
        )
        if not residual:
            self.residual = None
        elif in_channels == out_channels and stride == 1:
            self.residual = nn.Identity()
        else:
            self.residual = nn.Sequential(
                nn.Conv2d(in_channels, out_channels, 1, (stride, 1)), nn.BatchNorm2d(out_channels)
            )

    def forward(self, x: torch.Tensor, A: torch.Tensor) -> torch.Tensor:
        y = self.tcn(self.gcn(x, A))
        if self.residual is not None:
            y = y + self.residual(x)
        return torch.relu(y)


class STGCN(nn.Module):
    """ST-GCN classifier: (N, C, T, V, M) -> logits (N, num_classes).

    ``channels``/``strides`` give the block stack (default: the ten blocks 64, 64, 64, 64,
    128 (stride 2), 128, 128, 256 (stride 2), 256, 256); the first block has no residual.
    ``edge_importance`` adds a learnable (K, V, V) mask per block, multiplied onto the
    normalised adjacency. ``layout`` picks the graph when ``A`` is None: "yan" (the
    paper's) or "openpose-reference" (yysijie/st-gcn's, see :mod:`.graph`). Input batch
    norm runs per joint and channel (shared by people, so M may differ between training
    and inference).
    """

    def __init__(
        self,
        num_classes: int,
        in_channels: int = 3,
        channels=FULL_CHANNELS,
        strides=FULL_STRIDES,
        A=None,
        temporal_kernel: int = 9,
        dropout: float = 0.5,
        edge_importance: bool = True,
        layout: str = "yan",
    ):
        super().__init__()
        if len(channels) != len(strides):
            raise ValueError(f"channels ({len(channels)}) and strides ({len(strides)}) differ")
        A = torch.as_tensor(partitions(layout) if A is None else A, dtype=torch.float32)
        self.register_buffer("A", A)
        k, v = A.shape[0], A.shape[1]
        self.data_bn = nn.BatchNorm1d(in_channels * v)
        blocks, c_in = [], in_channels
        for i, (c, s) in enumerate(zip(channels, strides)):
            blocks.append(
                STGCNBlock(
                    c_in, c, k, s, temporal_kernel, 0.0 if i == 0 else dropout, residual=i > 0
                )
            )
            c_in = c
        self.blocks = nn.ModuleList(blocks)
        self.edge_importance = nn.ParameterList(
            [nn.Parameter(torch.ones_like(A), requires_grad=edge_importance) for _ in blocks]
        )
        self.fc = nn.Linear(c_in, num_classes)

    @classmethod
    def tiny(cls, num_classes: int, **kw) -> STGCN:
        """The smaller stack used on profile tiny (32, 32 (stride 2), 64)."""
        return cls(num_classes, channels=TINY_CHANNELS, strides=TINY_STRIDES, **kw)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Per-person pooled features (N, M, C_last)."""
        if x.dim() != 5:
            raise ValueError(f"expected input (N, C, T, V, M), got shape {tuple(x.shape)}")
        n, c, t, v, m = x.shape
        if v != self.A.shape[1]:
            raise ValueError(f"input has {v} joints, the graph has {self.A.shape[1]}")
        x = x.permute(0, 4, 3, 1, 2).reshape(n * m, v * c, t)
        x = self.data_bn(x).view(n * m, v, c, t).permute(0, 2, 3, 1)
        for block, imp in zip(self.blocks, self.edge_importance):
            x = block(x, self.A * imp)
        return x.mean(dim=(2, 3)).view(n, m, -1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.features(x).mean(dim=1))
