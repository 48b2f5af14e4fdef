"""ST-GCN blocks and stacks (paper 002, section 4.3, Figure 4.10)."""

import pytest
import torch

from perceptlab.pedestrians.stgcn import FULL_CHANNELS, STGCN, GraphConv, STGCNBlock

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_full_stack_is_the_ten_blocks_of_the_issue():
    m = STGCN(6)
    assert [b.gcn.out_channels for b in m.blocks] == [64, 64, 64, 64, 128, 128, 128, 256, 256, 256]
    assert list(FULL_CHANNELS) == [b.gcn.out_channels for b in m.blocks]
    assert m.blocks[0].residual is None and m.blocks[1].residual is not None
    assert len(m.edge_importance) == 10 and all(p.requires_grad for p in m.edge_importance)
    feats = m.eval().features(torch.randn(1, 3, 8, 18, 1))
    assert feats.shape == (1, 1, 256)


def test_graph_conv_matches_an_explicit_sum():
    torch.manual_seed(0)
    gc = GraphConv(3, 4, 3)
    x, A = torch.randn(2, 3, 5, 18), torch.rand(3, 18, 18)
    y = gc(x, A)
    z = gc.conv(x).view(2, 3, 4, 5, 18)
    ref = sum(z[:, k] @ A[k] for k in range(3))  # (n, c, t, v) @ (v, w)
    torch.testing.assert_close(y, ref)


def test_temporal_stride_halves_time_and_residual_keeps_shape():
    blk = STGCNBlock(8, 16, stride=2)
    out = blk(torch.randn(2, 8, 20, 18), torch.rand(3, 18, 18))
    assert out.shape == (2, 16, 10, 18) and (out >= 0).all()


def test_people_axis_is_averaged_so_order_and_copies_do_not_matter():
    torch.manual_seed(0)
    m = STGCN.tiny(6).eval()
    a, b = torch.randn(1, 3, 12, 18, 1), torch.randn(1, 3, 12, 18, 1)
    with torch.no_grad():
        ab, ba = m(torch.cat([a, b], -1)), m(torch.cat([b, a], -1))
        aa = m(torch.cat([a, a], -1))
        torch.testing.assert_close(ab, ba)
        torch.testing.assert_close(aa, m(a))  # holistic with one person repeated = that person


def test_edge_importance_learns_and_bad_input_is_named():
    m = STGCN.tiny(6)
    m(torch.randn(4, 3, 12, 18, 1)).sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in m.edge_importance)
    with pytest.raises(ValueError, match=r"\(N, C, T, V, M\)"):
        m(torch.randn(4, 3, 12, 18))
    with pytest.raises(ValueError, match="17 joints"):
        m(torch.randn(4, 3, 12, 17, 1))


def test_layout_option_selects_the_graph():
    from perceptlab.pedestrians.graph import partitions

    ref = STGCN.tiny(6, layout="openpose-reference")
    torch.testing.assert_close(ref.A, torch.as_tensor(partitions("openpose-reference")).float())
    assert not torch.equal(ref.A, STGCN.tiny(6).A)
    assert ref(torch.randn(2, 3, 8, 18, 1)).shape == (2, 6)
