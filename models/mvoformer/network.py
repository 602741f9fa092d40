"""MVOFormer's pose network (official `VOTransformer` without its DINOv3 wrapper): tensors in, tuples out.

flow + intrinsics -> 1/4 resize -> 4-channel ResNet -> 4 projected levels + sine/level positions ->
deformable encoder -> pose decoder (with the motion-semantic block when DINO tokens are given) ->
cumulative pose heads. DINO tokens are inputs: the backbone lives in `mvoformer.models.dinov3`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mvoformer.models.mvoformer.config import MVOFormerConfig
from mvoformer.models.mvoformer.decoder import Decoder
from mvoformer.models.mvoformer.encoder import Encoder
from mvoformer.models.mvoformer.heads import PoseHeads
from mvoformer.models.mvoformer.ms_deform_attn import MSDeformAttn
from mvoformer.models.mvoformer.position import sine_position
from mvoformer.models.mvoformer.resnet import ResNet
from mvoformer.models.sampling import Sampler


def _input_projections(config: MVOFormerConfig) -> nn.ModuleList:
    """1x1 conv + GroupNorm per ResNet stage, then stride-2 3x3 convs for the extra levels."""
    d, groups = config.hidden_dim, config.norm_groups
    projections = [nn.Sequential(nn.Conv2d(c, d, 1), nn.GroupNorm(groups, d)) for c in config.resnet_channels]
    in_channels = config.resnet_channels[-1]
    for _ in range(config.num_levels - 3):
        projections.append(nn.Sequential(nn.Conv2d(in_channels, d, 3, stride=2, padding=1), nn.GroupNorm(groups, d)))
        in_channels = d
    return nn.ModuleList(projections)


class PoseNetwork(nn.Module):
    """forward(flow, intrinsics, tokens_prev=None, tokens=None) -> (translations, rotations[, uncertainty]).

    flow (B, 2, H, W): pixels, frame t-1 -> t; intrinsics (B, 2, H, W): the intrinsics layer;
    tokens_prev, tokens (B, C, h, w): DINO tokens of frames t-1 and t (full configuration only;
    tokens_prev=None uses tokens for both, as the official temporal encoder does).
    Returns translations and rotations (L, B, 3), one per decoder layer (cumulative, before pose_std;
    the last is the prediction) and, in the full configuration only, uncertainty (L, B, 1, h, w).
    The flow-only network returns a 2-tuple, so its graph has no placeholder output.
    """

    def __init__(self, config: MVOFormerConfig | None = None, sampler: Sampler = Sampler.GRID) -> None:
        super().__init__()
        config = config or MVOFormerConfig.full()
        self.config = config
        d = config.hidden_dim
        self.resnet = ResNet(4, config.resnet_width, config.resnet_depths, config.resnet_norm)
        self.input_proj = _input_projections(config)
        self.level_embed = nn.Parameter(torch.empty(config.num_levels, d))
        self.query_embed = nn.Embedding(config.num_queries, 2 * d)
        self.reference_points = nn.Linear(d, 2)
        self.encoder = Encoder(config, sampler)
        self.decoder = Decoder(config, sampler)
        self.head = PoseHeads(config)
        # Not in the state dict: the official checkpoints carry no such tensor.
        self.register_buffer("pose_std", torch.tensor(config.pose_std, dtype=torch.float32), persistent=False)
        self.reset_parameters()
        if config.freeze_stem:
            self.resnet.freeze_stem()

    def reset_parameters(self) -> None:
        """The official initialisation (for training from scratch; checkpoints overwrite all of it)."""
        for conv in self.resnet.modules():
            if isinstance(conv, nn.Conv2d) and conv is not self.resnet.conv1:  # conv1 keeps PyTorch's default
                nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")
        # The official transformer applies xavier to every matrix it owns, MS block and RMS gammas included.
        for module in (self.encoder, self.decoder):
            for p in module.parameters():
                if p.dim() > 1:
                    nn.init.xavier_uniform_(p)
        for module in self.modules():
            if isinstance(module, MSDeformAttn):
                module.reset_parameters()
        nn.init.xavier_uniform_(self.reference_points.weight)
        nn.init.zeros_(self.reference_points.bias)
        nn.init.normal_(self.level_embed)
        for proj in self.input_proj:
            nn.init.xavier_uniform_(proj[0].weight)
            nn.init.zeros_(proj[0].bias)

    def forward(self, flow: Tensor, intrinsics: Tensor, tokens_prev: Tensor | None = None,
                tokens: Tensor | None = None) -> tuple[Tensor, ...]:
        self._check_inputs(flow, intrinsics, tokens_prev, tokens)
        if tokens is not None and tokens_prev is None:
            tokens_prev = tokens
        d = self.config.hidden_dim
        x = F.interpolate(torch.cat((flow, intrinsics), dim=1), scale_factor=1.0 / self.config.input_downsample,
                          mode="bilinear", align_corners=False)  # (B, 4, H/4, W/4)
        maps = self._levels(self.resnet(x))  # L x (B, D, h_l, w_l)
        shapes = tuple((int(m.shape[2]), int(m.shape[3])) for m in maps)
        src = torch.cat([m.flatten(2).transpose(1, 2) for m in maps], dim=1)  # (B, S, D)
        memory = self.encoder(src, self._positions(shapes, flow.device).to(src.dtype), shapes)
        b = flow.shape[0]
        query_pos, tgt = self.query_embed.weight.split(d, dim=1)  # (Q, D) each: position first, content second
        query_pos, tgt = query_pos.unsqueeze(0).expand(b, -1, -1), tgt.unsqueeze(0).expand(b, -1, -1)
        reference_points = self.reference_points(query_pos).sigmoid()  # (B, Q, 2)
        outputs, uncertainties = self.decoder(tgt, query_pos, reference_points, memory, shapes, tokens_prev, tokens)
        translations, rotations = self.head(outputs)  # (L, B, 3) each
        if not self.config.semantic:
            return translations, rotations
        return translations, rotations, torch.stack(uncertainties)  # (L, B, 1, h, w)

    def motion(self, translations: Tensor, rotations: Tensor) -> Tensor:
        """The deployed motion of the last layer, [t, rotvec] * pose_std: (B, 6)."""
        return torch.cat((translations[-1], rotations[-1]), dim=1) * self.pose_std

    def _positions(self, shapes: tuple[tuple[int, int], ...], device: torch.device) -> Tensor:
        """Sine position + learned level embedding of every token: (1, S, D)."""
        d, temperature = self.config.hidden_dim, self.config.position_temperature
        return torch.cat([sine_position(h, w, d, temperature, device).flatten(2).transpose(1, 2)
                          + self.level_embed[level].view(1, 1, -1) for level, (h, w) in enumerate(shapes)], dim=1)

    def _levels(self, stages: list[Tensor]) -> list[Tensor]:
        maps = [proj(stage) for proj, stage in zip(self.input_proj, stages)]
        extra_input = stages[-1]  # the first extra level reads layer4, later ones the previous level
        for proj in self.input_proj[len(stages):]:
            maps.append(proj(extra_input))
            extra_input = maps[-1]
        return maps

    def _check_inputs(self, flow: Tensor, intrinsics: Tensor, tokens_prev: Tensor | None, tokens: Tensor | None) -> None:
        if flow.dim() != 4 or flow.shape[1] != 2 or intrinsics.shape != flow.shape:
            raise ValueError(f"PoseNetwork: flow and intrinsics must both be (B, 2, H, W), "
                             f"got {tuple(flow.shape)} and {tuple(intrinsics.shape)}")
        if not self.config.semantic:
            if tokens is not None or tokens_prev is not None:
                raise ValueError("PoseNetwork: the flow-only configuration takes no DINO tokens")
            return
        if tokens is None:
            raise ValueError("PoseNetwork: the full configuration needs DINO tokens (B, C, h, w)")
        c = self.config.token_dim
        for name, t in (("tokens", tokens), ("tokens_prev", tokens_prev)):
            if t is not None and (t.dim() != 4 or t.shape[0] != flow.shape[0] or t.shape[1] != c
                                  or t.shape[2:] != tokens.shape[2:]):
                raise ValueError(f"PoseNetwork: {name} must be (B={flow.shape[0]}, {c}, h, w) like tokens, "
                                 f"got {tuple(t.shape)}")


class DeployedPoseNetwork(nn.Module):
    """The exported pose network (graph ``decoder``): (flow, intrinsics[, tokens_prev, tokens]) -> (motion (B, 6)
    [, U (B, 1, h, w)]).

    motion = cat(t[-1], r[-1]) * pose_std; the uncertainty is the last layer's (the official output).
    Puts the network in eval mode: dropout off, batch norms on their running statistics.
    """

    def __init__(self, network: PoseNetwork) -> None:
        super().__init__()
        self.network = network
        self.eval()

    def forward(self, flow: Tensor, intrinsics: Tensor, tokens_prev: Tensor | None = None,
                tokens: Tensor | None = None) -> tuple[Tensor, ...]:
        out = self.network(flow, intrinsics, tokens_prev, tokens)
        motion = self.network.motion(out[0], out[1])
        if len(out) == 2:
            return (motion,)
        return motion, out[2][-1]
