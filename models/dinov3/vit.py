"""DINOv3 vision transformer (``dinov3/models/vision_transformer.py: DinoVisionTransformer``), inference paths.

Token order ``[cls, storage_1..S, patches (row-major)]``. ``forward_features`` equals the official
``get_intermediate_layers(x, n=4, reshape=True)[-1]``, which is what MVOFormer consumes: the last block's
output through the final ``norm`` (the same LayerNorm as ``x_norm_patchtokens``; the released small models
have no separate class-token norm), class and storage tokens dropped, reshaped to the patch grid.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .config import DINOv3Config
from .layers import Block, LayerScale, PatchEmbed
from .rope import RopeEmbedding


class DINOv3ViT(nn.Module):
    """A DINOv3 ViT whose ``state_dict`` has exactly the released ``.pth`` keys, in the same order.

    ``mask_token`` is kept for strict loading only; inference never masks.
    """

    def __init__(self, config: DINOv3Config) -> None:
        super().__init__()
        self.config = config
        c = config.embed_dim
        self.cls_token = nn.Parameter(torch.zeros(1, 1, c))
        if config.n_storage_tokens:
            self.storage_tokens = nn.Parameter(torch.zeros(1, config.n_storage_tokens, c))
        self.mask_token = nn.Parameter(torch.zeros(1, c))
        self.patch_embed = PatchEmbed(config)
        self.rope_embed = RopeEmbedding(config)
        self.blocks = nn.ModuleList(Block(config) for _ in range(config.depth))
        self.norm = nn.LayerNorm(c, eps=config.norm_eps)
        self.init_weights()

    def forward(self, image: Tensor) -> Tensor:
        """Same as ``forward_features``, so the module exports as is."""
        return self.forward_features(image)

    def forward_features(self, image: Tensor) -> Tensor:
        """image (B, 3, H, W), normalised, H and W multiples of the patch -> (B, C, H/p, W/p) patch tokens."""
        tokens, (h, w) = self.encode(image)  # (B, 1+S+h*w, C)
        patches = tokens[:, self.config.num_prefix_tokens:]  # (B, h*w, C)
        return patches.reshape(-1, h, w, self.config.embed_dim).permute(0, 3, 1, 2).contiguous()  # (B, C, h, w)

    def forward_cls(self, image: Tensor) -> Tensor:
        """image (B, 3, H, W) -> (B, C) class token after the final norm (the official ``x_norm_clstoken``)."""
        return self.encode(image)[0][:, 0]

    def encode(self, image: Tensor) -> tuple[Tensor, tuple[int, int]]:
        """All tokens after the final norm, (B, 1+S+h*w, C), and the patch grid (h, w)."""
        x, (h, w) = self.embed(image)
        for block, rope in zip(self.blocks, self._ropes(h, w)):
            x = block(x, rope)
        return self.norm(x), (h, w)

    def embed(self, image: Tensor) -> tuple[Tensor, tuple[int, int]]:
        """Patch embedding with the class and storage tokens in front: (B, 1+S+h*w, C) and (h, w)."""
        patches = self.patch_embed(image)  # (B, C, h, w)
        h, w = patches.shape[-2], patches.shape[-1]
        patches = patches.flatten(2).transpose(1, 2)  # (B, h*w, C)
        batch = patches.shape[0]
        prefix = [self.cls_token.expand(batch, -1, -1)]  # (B, 1, C)
        if self.config.n_storage_tokens:
            prefix.append(self.storage_tokens.expand(batch, -1, -1))  # (B, S, C)
        return torch.cat((*prefix, patches), dim=1), (h, w)

    def _ropes(self, h: int, w: int) -> list[tuple[Tensor, Tensor]]:
        """One (sin, cos) per block. The official model evaluates RoPE before every block; in training each
        evaluation draws a new coordinate augmentation, at eval they are all the same table."""
        if self.training:
            return [self.rope_embed(h, w) for _ in self.blocks]
        return [self.rope_embed(h, w)] * len(self.blocks)

    @torch.no_grad()
    def init_weights(self) -> None:
        """Random initialisation in the official scheme's spirit (truncated normal 0.02, LayerScale init).
        ``bias_mask`` and ``periods`` hold their fixed values from construction."""
        nn.init.normal_(self.cls_token, std=0.02)
        if self.config.n_storage_tokens:
            nn.init.normal_(self.storage_tokens, std=0.02)
        nn.init.zeros_(self.mask_token)
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.trunc_normal_(module.weight, std=0.02)
                if module.bias is not None:
                    nn.init.zeros_(module.bias)
            elif isinstance(module, nn.LayerNorm):
                module.reset_parameters()
            elif isinstance(module, LayerScale):
                nn.init.constant_(module.gamma, self.config.layerscale_init)
