"""The networks of paper 004, section 2.1.1 (Figure 1) and 2.1.2 (Figure 2).

All of them read the k LSA coordinates of an image as a one-channel image. The paper does
not say how it arranged the vector; :func:`input_grid` offers two layouts:

- ``"grid"``: row-major (h, w) with h * w = k and h the largest divisor of k not above
  sqrt(k) (k = 64 -> 8 x 8), read with the paper's [2, 2] or [1, 2] filters and max
  pooling after the second and fourth convolution;
- ``"row"``: (1, k), so a [1, 2] filter runs along the component index (a 1-D
  convolution over LSA components; a [2, 2] filter sees one row of zero padding).

LSA coordinates have no spatial order, so a 2 x 2 neighbourhood of the 8 x 8 grid mixes
four unrelated components, and max pooling then keeps one of each pair of features and
drops the rest. On the twin this is what kept the CNNs at the mean predictor (train loss
falling to 0.2 while the validation error stayed at 1.0); ``pooling="none"`` keeps every
component's features for the dense layers (see the notebook's training curves).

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
LAYOUTS = ("grid", "row")
POOLINGS = ("max", "none")


def grid_shape(k: int) -> tuple[int, int]:
    """(h, w) with h * w = k and h the largest divisor of k with h <= sqrt(k)."""
    h = max(d for d in range(1, math.isqrt(k) + 1) if k % d == 0)
    return h, k // h


def input_grid(k: int, layout: str = "grid") -> tuple[int, int]:
    """The (h, w) image the CNNs read k LSA coordinates as: see the module docstring."""
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    return grid_shape(k) if layout == "grid" else (1, int(k))


def _pool(pooling: str, kernel) -> list[nn.Module]:
    if pooling not in POOLINGS:
        raise ValueError(f"pooling must be one of {POOLINGS}, got {pooling!r}")
    return [nn.MaxPool2d(kernel, ceil_mode=True)] if pooling == "max" else []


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

    (B, 1, h, w) -> (B, filters[3] * h' * w'): with ``pooling="max"`` h' = ceil(ceil(h/2)/2)
    (a (2, 2) pool, or (1, 2) on a one-row input), with ``"none"`` h' = h, w' = w. 'same'
    padding keeps small grids alive; ``ceil_mode`` pooling never drops a row or column.
    """

    def __init__(
        self,
        grid: tuple[int, int],
        filters=(128, 32, 32, 16),
        filter_size=(2, 2),
        in_channels: int = 1,
        pooling: str = "max",
    ):
        super().__init__()
        if len(filters) != 4:
            raise ValueError(f"filters must list 4 counts, got {filters}")
        if tuple(filter_size) not in FILTER_SIZES:
            raise ValueError(f"filter_size must be one of {FILTER_SIZES}, got {filter_size}")
        chans = (in_channels, *filters)
        h, w = grid
        kernel = (1, 2) if h == 1 else (2, 2)  # a one-row input is pooled along the row only
        layers: list[nn.Module] = []
        for i in range(4):
            layers += [*_same_conv(chans[i], chans[i + 1], filter_size), nn.Tanh()]
            if i in (1, 3):
                layers += _pool(pooling, kernel)
        self.net = nn.Sequential(*layers, nn.Flatten())
        if pooling == "max":
            h = math.ceil(math.ceil(h / kernel[0]) / kernel[0])
            w = math.ceil(math.ceil(w / 2) / 2)
        self.out_features = filters[3] * h * w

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
        pooling: str = "max",
    ):
        super().__init__()
        if n_dense not in (2, 4):
            raise ValueError(f"n_dense must be 2 or 4, got {n_dense}")
        self.grid = tuple(grid)
        self.trunk = ConvTrunk(self.grid, filters, filter_size, pooling=pooling)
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
        pooling: str = "max",
    ):
        super().__init__()
        args = (filter_size, activation, n_dense, pooling)
        self.rotation = PoseCNN(grid, 4, rot_filters, *args)
        self.translation = PoseCNN(grid, 3, trans_filters, *args)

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
        pooling: str = "max",
    ):
        super().__init__()
        if n_dense not in (2, 4):
            raise ValueError(f"n_dense must be 2 or 4, got {n_dense}")
        self.grid = tuple(grid)
        self.trunk = ConvTrunk(self.grid, filters, filter_size, pooling=pooling)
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
    away, before the dense layers (``pooling="none"`` drops it, as in :class:`ConvTrunk`).
    """

    def __init__(
        self,
        n_agents: int,
        length: int,
        filters=(32, 32),
        filter_size=(2, 2),
        activation: str = "tanh+linear",
        hidden=(128, 64),
        pooling: str = "max",
    ):
        super().__init__()
        self.shape = (n_agents, length)
        c1, c2 = filters
        self.conv = nn.Sequential(
            *_same_conv(1, c1, filter_size),
            nn.Tanh(),
            *_pool(pooling, (1, 2)),
            *_same_conv(c1, c2, filter_size),
            nn.Tanh(),
            *_pool(pooling, (1, 2)),
            nn.Flatten(),
        )
        cols = math.ceil(math.ceil(length / 2) / 2) if pooling == "max" else length
        flat = c2 * n_agents * cols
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


class BestEpochPose(nn.Module):
    """The rotation outputs of one epoch's network and the translation outputs of another's
    (the paper keeps the best epoch for rotation and for translation apart).

    ``forward(x)`` -> (B, 7) = [rotation(x)[:, :4], translation(x)[:, 4:]]; with
    ``return_hidden`` (agents only) the 128 hidden values are the rotation network's 64
    rotation units and the translation network's 64 translation units.
    """

    def __init__(self, rotation: nn.Module, translation: nn.Module):
        super().__init__()
        self.rotation, self.translation = rotation, translation

    def forward(self, x, return_hidden: bool = False):
        if not return_hidden:
            return torch.cat([self.rotation(x)[:, :4], self.translation(x)[:, 4:]], dim=1)
        (out_r, hid_r), (out_t, hid_t) = (
            m(x, return_hidden=True) for m in (self.rotation, self.translation)
        )
        out = torch.cat([out_r[:, :4], out_t[:, 4:]], dim=1)
        return out, torch.cat([hid_r[:, :64], hid_t[:, 64:]], dim=1)
