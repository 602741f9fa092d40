"""MVOFormer's training loss (official `SetCriterion` with the `build` weights), on PoseNetwork's outputs.

Per decoder layer l: pose = 0.5 * L1(t_l / max(|t_l|, 1e-6), t_gt) + 0.5 * L1(r_l, r_gt) and
0.3 * uncertainty loss; layers weighted 0.2, 0.3, ... (auxiliary) and 1.0 (the last). Targets are the
ground-truth motions divided by pose_std with the translation renormalised to unit length, as the
official dataset (`Tool/Datasets/VODataest.py: get_pose_data`) prepares them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from mvoformer.models.mvoformer.config import POSE_STD


@dataclass(frozen=True)
class LossWeights:
    translation: float = 0.5  # trans_loss_coef
    rotation: float = 0.5  # rot_loss_coef
    uncertainty: float = 0.3  # loss_uncertainty
    uncertainty_regularizer: float = 0.8  # uncertainty_regularizer_weight (the paper also says 0.5)
    aux_layers: tuple[float, ...] = (0.2, 0.3, 0.4, 0.6, 0.8)  # official weight_layers for layers 0, 1, ...


def motion_targets(motion: Tensor, pose_std: tuple[float, ...] = POSE_STD) -> Tensor:
    """Ground-truth motions (B, 6) [t, rotvec] -> training targets (B, 6): / pose_std, unit translation."""
    scaled = motion / torch.as_tensor(pose_std, dtype=motion.dtype, device=motion.device)
    t = scaled[:, :3] / (scaled[:, :3].norm(dim=1, keepdim=True) + 1e-15)
    return torch.cat([t, scaled[:, 3:]], dim=1)


def pose_loss(translation: Tensor, rotation: Tensor, target: Tensor) -> tuple[Tensor, Tensor]:
    """L1 of the unit predicted translation and of the rotation: translation, rotation (B, 3), target (B, 6)."""
    t = translation.float()
    t = (t / t.norm(dim=1, keepdim=True).clamp(min=1e-6)).to(translation.dtype)
    return (t - target[:, :3]).abs().mean(), (rotation - target[:, 3:]).abs().mean()


def uncertainty_loss(uncertainty: Tensor, similarity: Tensor, valid: Tensor, regularizer: float = 0.8) -> Tensor:
    """mean_valid(clip(2 - 2 cos, 0, 1) / (2 U^2)) + regularizer * max(mean_valid(log U), -5).

    uncertainty (B, 1, h, w), similarity (B, h, w), valid (B, 1, h, w). Zero when no token is valid or
    the value is not finite (then without gradient), as in the official loss.
    """
    u = uncertainty.clamp(min=1e-4)
    weight = (1 / (2 * u.pow(2))).clamp(max=1e4)
    dissimilarity = (1 - similarity.sub(0.5).div(0.5)).clip(0.0, 1).unsqueeze(1)  # (B, 1, h, w)
    count = valid.sum()
    if count <= 0:
        return uncertainty.new_zeros(())
    data = (dissimilarity * weight * valid).sum() / count
    log_u = (torch.log(u + 1e-8) * valid).sum() / count
    loss = data + regularizer * log_u.clamp(min=-5.0)
    if not torch.isfinite(loss):
        return uncertainty.new_zeros(())
    return loss


def mvoformer_loss(translations: Tensor, rotations: Tensor, target: Tensor, uncertainty: Tensor | None = None,
                   similarity: Tensor | None = None, valid: Tensor | None = None,
                   weights: LossWeights = LossWeights()) -> tuple[Tensor, dict[str, Tensor]]:
    """Total weighted loss and its unweighted parts.

    translations, rotations (L, B, 3) from PoseNetwork; target (B, 6) from `motion_targets`;
    uncertainty (L, B, 1, h, w) with similarity (B, h, w) and valid (B, 1, h, w) from `token_similarity`
    (all None for the flow-only network: its uncertainty terms are 0). Parts use the official names:
    `loss_trans`, `loss_rot`, `loss_uncertainty` for the last layer, with suffix `_{l}` for layer l < L-1.
    """
    layers = translations.shape[0]
    if layers - 1 > len(weights.aux_layers):
        raise ValueError(f"mvoformer_loss: {layers} layers but only {len(weights.aux_layers)} auxiliary weights")
    parts: dict[str, Tensor] = {}
    total = translations.new_zeros(())
    for layer in range(layers):
        last = layer == layers - 1
        suffix, layer_weight = ("", 1.0) if last else (f"_{layer}", weights.aux_layers[layer])
        trans, rot = pose_loss(translations[layer], rotations[layer], target)
        if uncertainty is None:
            unc = translations.new_zeros(())
        else:
            unc = uncertainty_loss(uncertainty[layer], similarity, valid, weights.uncertainty_regularizer)
        parts.update({f"loss_trans{suffix}": trans, f"loss_rot{suffix}": rot, f"loss_uncertainty{suffix}": unc})
        total = total + layer_weight * (weights.translation * trans + weights.rotation * rot + weights.uncertainty * unc)
    return total, parts
