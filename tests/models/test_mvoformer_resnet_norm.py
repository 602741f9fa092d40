"""The trainable-BatchNorm trunk (for models trained from scratch) equals the frozen one in eval mode."""

import dataclasses

import pytest
import torch

from mvoformer.models.mvoformer import MVOFormerConfig, PoseNetwork


def test_batch_norm_trunk_equals_frozen_trunk_in_eval():
    torch.manual_seed(0)
    frozen_cfg = MVOFormerConfig.tiny(semantic=False)
    frozen = PoseNetwork(frozen_cfg).eval()
    state = frozen.state_dict()
    g = torch.Generator().manual_seed(1)
    for k in state:  # non-trivial statistics, so the affine map is really exercised
        if k.startswith("resnet.") and k.endswith(("running_mean", "bias")):
            state[k] = torch.randn(state[k].shape, generator=g) * 0.1
        if k.startswith("resnet.") and k.endswith(("running_var", "weight")) and state[k].ndim == 1:
            state[k] = torch.rand(state[k].shape, generator=g) + 0.5
    frozen.load_state_dict(state)
    batch = PoseNetwork(dataclasses.replace(frozen_cfg, resnet_norm="batch")).eval()
    missing, unexpected = batch.load_state_dict(state, strict=False)
    assert unexpected == [] and all(k.endswith("num_batches_tracked") for k in missing)
    flow = torch.randn(1, 2, 64, 96) * 3
    intr = torch.randn(1, 2, 64, 96)
    with torch.no_grad():
        for a, b in zip(frozen(flow, intr), batch(flow, intr)):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    assert any(p.requires_grad for n, p in batch.named_parameters() if n.startswith("resnet.") and "bn" in n)


def test_unknown_norm_is_refused():
    with pytest.raises(ValueError, match="resnet_norm"):
        MVOFormerConfig(resnet_norm="group")
