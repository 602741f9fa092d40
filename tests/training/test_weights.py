"""Starting weights: torchvision ImageNet ResNet files into the flow encoder (the official stage-1 start)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from mvoformer.models.mvoformer import MVOFormerConfig, PoseNetwork
from mvoformer.models.training.weights import load_resnet_weights


def torchvision_file(tmp_path, network: PoseNetwork):
    """A state dict laid out as torchvision saves a ResNet: 3-channel conv1, fc, num_batches_tracked."""
    torch.manual_seed(0)
    state = {k.removeprefix("resnet."): torch.randn_like(v) for k, v in network.state_dict().items()
             if k.startswith("resnet.")}
    state["conv1.weight"] = torch.randn(state["conv1.weight"].shape[0], 3, 7, 7)
    state.update({"fc.weight": torch.randn(10, 8), "fc.bias": torch.randn(10),
                  "bn1.num_batches_tracked": torch.tensor(7), "layer1.0.bn1.num_batches_tracked": torch.tensor(7)})
    path = tmp_path / "resnet.pth"
    torch.save(state, path)
    return path, state


def test_imagenet_resnet_loads_except_conv1(tmp_path):
    network = PoseNetwork(MVOFormerConfig.tiny(semantic=False))
    conv1 = network.resnet.conv1.weight.detach().clone()
    path, state = torchvision_file(tmp_path, network)
    loaded = load_resnet_weights(network, path)
    own = network.resnet.state_dict()
    assert loaded == len(own) - 1
    assert torch.equal(own["conv1.weight"], conv1)  # the 4-channel conv stays new, as in the official backbone
    assert all(torch.equal(own[k], state[k]) for k in own if k != "conv1.weight")


def test_wrong_widths_are_refused(tmp_path):
    path, _ = torchvision_file(tmp_path, PoseNetwork(MVOFormerConfig.tiny(semantic=False)))
    wider = PoseNetwork(dataclasses.replace(MVOFormerConfig.tiny(semantic=False), resnet_width=8))
    with pytest.raises(ValueError, match="not a torchvision ResNet of the configured widths: mis-shaped"):
        load_resnet_weights(wider, path)
    with pytest.raises(ValueError, match="no such file"):
        load_resnet_weights(wider, tmp_path / "absent.pth")
