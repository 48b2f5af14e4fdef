"""The networks of paper 004, section 2.1.1 (Figure 1) and 2.1.2 (Figure 2).

All of them read a 2D grid: the k LSA coordinates of an image reshaped row-major to
(1, h, w) with h*w = k and h the largest divisor of k not above sqrt(k) (k = 64 -> 8 x 8,
k = 16 -> 4 x 4); the paper does not say how it arranged the vector, this is our choice.

Activation names follow the paper's Table 1: ``"tanh+linear"`` = tanh after every
convolution and hidden dense layer, linear output; ``"tanh+relu+linear"`` = tanh in the
convolutions, ReLU in the hidden dense layers, linear output. ``n_dense`` counts the dense
layers on the path to an output including the output layer: 4 (hidden 256, 128, 64) or 2
("reduce dense": hidden 64).
"""

from __future__ import annotations

import math

import torch
from torch import nn

ACTIVATIONS = ("tanh+linear", "tanh+relu+linear")
FILTER_SIZES = ((2, 2), (1, 2))


def grid_shape(k: int) -> tuple[int, int]:
    """(h, w) with h * w = k and h the largest divisor of k with h <= sqrt(k)."""
    h = max(d for d in range(1, math.isqrt(k) + 1) if k % d == 0)
    return h, k // h


def _same_conv(c_in: int, c_out: int, filter_size) -> list[nn.Module]:
    """A stride-1 convolution whose output has its input's size (Keras 'same').

    Even kernels need one more pad on the right/bottom; an explicit ZeroPad2d does that
    without the extra copy (and warning) of ``padding='same'`` with even kernels.
    """
    kh, kw = filter_size
    return [nn.ZeroPad2d((0, kw - 1, 0, kh - 1)), nn.Conv2d(c_in, c_out, (kh, kw))]


def _hidden_act(activation: str) -> nn.Module:
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
    return nn.Tanh() if activation == "tanh+linear" else nn.ReLU()


def _dense(sizes, activation: str) -> nn.Sequential:
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), _hidden_act(activation)]
    return nn.Sequential(*layers)


class ConvTrunk(nn.Module):
    """Four convolutions (tanh), max pooling after the second and the fourth, flatten.

    (B, 1, h, w) -> (B, filters[3] * ceil(ceil(h/2)/2) * ceil(ceil(w/2)/2)). 'same'
    padding keeps small grids alive; ``ceil_mode`` pooling never drops a row or column.
    """

    def __init__(
        self,
        grid: tuple[int, int],
        filters=(128, 32, 32, 16),
        filter_size=(2, 2),
        in_channels: int = 1,
    ):
        super().__init__()
        if len(filters) != 4:
            raise ValueError(f"filters must list 4 counts, got {filters}")
        if tuple(filter_size) not in FILTER_SIZES:
            raise ValueError(f"filter_size must be one of {FILTER_SIZES}, got {filter_size}")
        chans = (in_channels, *filters)
        layers: list[nn.Module] = []
        for i in range(4):
            layers += [*_same_conv(chans[i], chans[i + 1], filter_size), nn.Tanh()]
            if i in (1, 3):
                layers.append(nn.MaxPool2d(2, ceil_mode=True))
        self.net = nn.Sequential(*layers, nn.Flatten())
        h, w = grid
        self.out_features = (
            filters[3] * math.ceil(math.ceil(h / 2) / 2) * math.ceil(math.ceil(w / 2) / 2)
        )

    def forward(self, x):
        return self.net(x)


class PoseCNN(nn.Module):
    """One CNN of the combined-domain model (Figure 1): grid -> ``out`` pose parameters."""

    def __init__(
        self,
        grid,
        out: int,
        filters=(128, 32, 32, 16),
        filter_size=(2, 2),
        activation: str = "tanh+relu+linear",
        n_dense: int = 4,
    ):
        super().__init__()
        if n_dense not in (2, 4):
            raise ValueError(f"n_dense must be 2 or 4, got {n_dense}")
        self.grid = tuple(grid)
        self.trunk = ConvTrunk(self.grid, filters, filter_size)
        hidden = (256, 128, 64) if n_dense == 4 else (64,)
        self.hidden = _dense((self.trunk.out_features, *hidden), activation)
        self.out = nn.Linear(hidden[-1], out)

    def forward(self, x):
        return self.out(self.hidden(self.trunk(x.view(-1, 1, *self.grid))))


class CombinedDomainModel(nn.Module):
    """Section 2.1.1: a rotation CNN (4 outputs) and a translation CNN (3), sharing nothing.

    (B, k) LSA vectors -> (B, 7) = [r_1234, t_123]. Training both under one loss that is
    the sum of their MSEs is the same as training them apart: their gradients never mix.
    """

    def __init__(
        self,
        grid,
        rot_filters=(128, 32, 32, 16),
        trans_filters=(128, 16, 64, 16),
        filter_size=(2, 2),
        activation: str = "tanh+relu+linear",
        n_dense: int = 4,
    ):
        super().__init__()
        self.rotation = PoseCNN(grid, 4, rot_filters, filter_size, activation, n_dense)
        self.translation = PoseCNN(grid, 3, trans_filters, filter_size, activation, n_dense)

    def forward(self, x):
        return torch.cat([self.rotation(x), self.translation(x)], dim=1)


class DomainSpecificAgent(nn.Module):
    """Section 2.1.2: the single-model structure trained on one domain, rotation and
    translation in one network, with a 64-unit rotation and a 64-unit translation layer
    before the outputs.

    ``forward(x)`` -> (B, 7); ``forward(x, return_hidden=True)`` -> ((B, 7), (B, 128)) where
    the 128 values are the two 64-unit layers (what Method B hands on).
    """

    def __init__(
        self,
        grid,
        filters=(64, 128, 128, 128),
        filter_size=(2, 2),
        activation: str = "tanh+linear",
        n_dense: int = 4,
    ):
        super().__init__()
        if n_dense not in (2, 4):
            raise ValueError(f"n_dense must be 2 or 4, got {n_dense}")
        self.grid = tuple(grid)
        self.trunk = ConvTrunk(self.grid, filters, filter_size)
        shared = (256, 128) if n_dense == 4 else ()
        width = shared[-1] if shared else self.trunk.out_features
        self.shared = _dense((self.trunk.out_features, *shared), activation)
        self.rot_hidden = _dense((width, 64), activation)
        self.trans_hidden = _dense((width, 64), activation)
        self.rot_out, self.trans_out = nn.Linear(64, 4), nn.Linear(64, 3)

    def forward(self, x, return_hidden: bool = False):
        z = self.shared(self.trunk(x.view(-1, 1, *self.grid)))
        hr, ht = self.rot_hidden(z), self.trans_hidden(z)
        out = torch.cat([self.rot_out(hr), self.trans_out(ht)], dim=1)
        return (out, torch.cat([hr, ht], dim=1)) if return_hidden else out


class DomainRelationshipAgent(nn.Module):
    """Section 2.1.2: two convolutions, two max-pooling layers, dense layers -> 7 parameters.

    Input (B, n_agents, L): one row per domain-specific agent, L = 7 (Method A, the agents'
    outputs) or 128 (Method B, the agents' layers before the output). Kernels span (2, 2)
    or (1, 2) ('same' padding); pooling is (1, 2) so the agent rows are compared, not merged
    away, before the dense layers.
    """

    def __init__(
        self,
        n_agents: int,
        length: int,
        filters=(32, 32),
        filter_size=(2, 2),
        activation: str = "tanh+linear",
        hidden=(128, 64),
    ):
        super().__init__()
        self.shape = (n_agents, length)
        c1, c2 = filters
        self.conv = nn.Sequential(
            *_same_conv(1, c1, filter_size),
            nn.Tanh(),
            nn.MaxPool2d((1, 2), ceil_mode=True),
            *_same_conv(c1, c2, filter_size),
            nn.Tanh(),
            nn.MaxPool2d((1, 2), ceil_mode=True),
            nn.Flatten(),
        )
        flat = c2 * n_agents * math.ceil(math.ceil(length / 2) / 2)
        self.hidden = _dense((flat, *hidden), activation)
        self.out = nn.Linear(hidden[-1], 7)

    def forward(self, x):
        return self.out(self.hidden(self.conv(x.view(-1, 1, *self.shape))))


def arrange_method_a(outputs) -> torch.Tensor:
    """Method A: the agents' 7 outputs, one row per agent: list of (N, 7) -> (N, n_agents, 7)."""
    return torch.stack([torch.as_tensor(o) for o in outputs], dim=1)


def arrange_method_b(hidden) -> torch.Tensor:
    """Method B: the agents' 128 values before the output: list of (N, 128) -> (N, n, 128)."""
    return torch.stack([torch.as_tensor(h) for h in hidden], dim=1)
