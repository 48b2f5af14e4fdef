import pytest
import torch

from perceptlab.profiling import bench as pb


@pytest.mark.parametrize("name", pb.REFERENCE_NETS)
def test_reference_nets_take_one_depth_channel(name):
    net = pb.reference_net(name)
    assert not net.training
    with torch.no_grad():
        out = net(torch.zeros(1, 1, 32, 32))
    assert out.shape == (1, 1000)


def test_reference_net_rejects_unknown_name():
    with pytest.raises(ValueError, match="unknown reference net"):
        pb.reference_net("vgg19")
