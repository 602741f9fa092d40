"""The exportable graphs: for each contract graph its export module, its example inputs and its tolerances.

The exporter, the CLI (verification after export) and the parity tests all iterate ``graph_specs``; I/O
names come from ``runtime/contract.py``. Example inputs are realistic rather than random: two frames of a
smooth texture moving (+3, +2) px, their fnet features and DINO tokens from the torch models, the
Sea-RAFT flow between them (a synthetic flow of the same motion for DIS models), and the intrinsics
layer of a 90-degree camera.

``TOLERANCES`` is the one tolerance table: the largest accepted ``Parity.rel`` (max abs error over the
output's max abs value) of ONNX Runtime CPU against torch eager, per graph and output, float32;
``REDUCED_TOLERANCES`` the same for a reduced-precision graph against its fp32 graph.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mvoformer.export import wrappers
from mvoformer.export.sources import ExportModels
from mvoformer.models.pipeline import torch_chain
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.contract import Configuration, FlowSource, Graph, graph_inputs, graph_outputs, required_graphs
from mvoformer.runtime.precision import Precision
from mvoformer.runtime.preprocess import intrinsics_layer

# Relative to the output's scale (see the module docstring). Convolutions, matmuls and softmaxes sum in
# another order in ORT than in torch (~1e-7 relative per op); measured on random weights (tiny and
# 480x640) every output stays below 5e-6. The flow graph iterates: each refinement feeds its flow back
# into the correlation lookup, so rounding grows with the iteration count and the network's gain; it
# reached 4e-7 of the flow's scale (6e-6 px on flows of 14 px) at 480x640, 4 iterations. 1e-4 leaves a
# margin for trained weights (larger flows, sharper softmaxes) and is still 0.01 px on a 100 px flow.
TOLERANCES: dict[tuple[Graph, str], float] = {
    (Graph.FLOW_FEATURES, "features"): 1e-5,
    (Graph.FLOW, "flow"): 1e-4,
    (Graph.DINO, "tokens"): 1e-4,
    (Graph.POSE_NETWORK, "motion"): 1e-4,
    (Graph.POSE_NETWORK, "uncertainty"): 1e-4,
}
# A reduced graph against its fp32 graph, on the calibration frames (every sample stacked into one Parity),
# and the chain of reduced graphs against the fp32 chain (motions). Measured (docs/precision.md), int8:
# random weights, tiny: features 1.7e-2, flow 5.3e-2, tokens 6.6e-2, motion 9.3e-2, uncertainty 4.4e-2,
# chained motion 0.11; random weights, 480x640: features 4.6e-2, flow 3.4e-2, tokens 0.11; the trained
# default model's pose network 3.3e-2. fp16 (emulated): at most 5.4e-3 (tiny tokens), 4.4e-3 at 480x640.
# Each tolerance is about 1.5x the largest measured: it catches a broken reduction (a wrong scale, a
# coordinate in fp16, an overflow) without pretending to bound accuracy, which the accuracy benchmark
# measures (ATE change). An int8 candidate beyond its tolerance is not kept; an fp16 graph beyond it fails.
REDUCED_TOLERANCES: dict[tuple[Precision, Graph, str], float] = {
    (Precision.INT8, Graph.FLOW_FEATURES, "features"): 0.1,
    (Precision.INT8, Graph.FLOW, "flow"): 0.1,
    (Precision.INT8, Graph.DINO, "tokens"): 0.15,
    (Precision.INT8, Graph.POSE_NETWORK, "motion"): 0.15,
    (Precision.INT8, Graph.POSE_NETWORK, "uncertainty"): 0.1,
    (Precision.FP16, Graph.FLOW_FEATURES, "features"): 1e-2,
    (Precision.FP16, Graph.FLOW, "flow"): 1e-2,
    (Precision.FP16, Graph.DINO, "tokens"): 1e-2,
    (Precision.FP16, Graph.POSE_NETWORK, "motion"): 1e-2,
    (Precision.FP16, Graph.POSE_NETWORK, "uncertainty"): 1e-2,
}
REDUCED_PIPELINE_TOLERANCE: dict[Precision, float] = {Precision.INT8: 0.2, Precision.FP16: 1e-2}
# Motions at the end of the chain (flow, tokens and decoder in turn, through mvoformer.runtime.Odometry)
# against TorchPipeline: every graph's rounding reaches the decoder (measured: 1e-6).
PIPELINE_MOTION_TOLERANCE = 1e-4

SHIFT = (3.0, 2.0)  # (dx, dy) pixels per frame of the example frames
EXAMPLE_FOV_DEGREES = 90.0


def textured_frames(count: int, height: int, width: int, step: tuple[float, float] = SHIFT, seed: int = 0) -> Tensor:
    """(count, 3, H, W) RGB frames in [0, 255], integer valued (so they survive a uint8 round trip): a smooth
    random texture with fine grain, frame k shifted by k * step (dx, dy) pixels (a pure translation)."""
    g = torch.Generator().manual_seed(seed)
    margin = int(np.ceil(max(abs(step[0]), abs(step[1])) * max(count - 1, 1))) + 1
    big_h, big_w = height + 2 * margin, width + 2 * margin
    coarse = torch.rand(1, 3, big_h // 8 + 2, big_w // 8 + 2, generator=g)
    texture = F.interpolate(coarse, size=(big_h, big_w), mode="bicubic", align_corners=False)
    texture = 255 * (0.8 * texture + 0.2 * torch.rand(1, 3, big_h, big_w, generator=g))  # (1, 3, bh, bw)
    frames = []
    for k in range(count):
        # frame_k(x) = texture(x - k * step): the content moves by +step per frame.
        x0 = int(round(margin - k * step[0]))
        y0 = int(round(margin - k * step[1]))
        frames.append(texture[:, :, y0:y0 + height, x0:x0 + width])
    return torch.cat(frames).round().clamp(0, 255)  # (count, 3, H, W)


def example_intrinsics(height: int, width: int) -> Intrinsics:
    f = 0.5 * width / np.tan(np.radians(EXAMPLE_FOV_DEGREES) / 2)
    return Intrinsics(f, f, width / 2, height / 2)


@dataclass
class Examples:
    """The inputs of every graph at one size, computed once from the torch models."""

    configuration: Configuration
    image1: Tensor  # (1, 3, H, W)
    image2: Tensor
    intrinsics: Tensor  # (1, 2, H, W)
    flow: Tensor  # (1, 2, H, W) frame 1 -> 2
    features1: Tensor | None = None  # (1, 256, H/8, W/8)
    features2: Tensor | None = None
    tokens1: Tensor | None = None  # (1, C, h, w)
    tokens2: Tensor | None = None


@torch.no_grad()
def make_examples(models: ExportModels, height: int, width: int, seed: int = 0) -> Examples:
    """Two example frames through the runtime's chain of the torch models: every graph's inputs."""
    frames = textured_frames(2, height, width, seed=seed)
    layer = torch.from_numpy(intrinsics_layer(height, width, example_intrinsics(height, width))[None])
    chain = torch_chain(models.decoder, models.sea_raft, models.dino)
    first, second = chain.encode(frames[:1]), chain.encode(frames[1:])
    if models.sea_raft is not None:
        flow = chain.flow(first, second)
    else:
        # What a flow method would return for this motion, with some spatial variation.
        g = torch.Generator().manual_seed(seed + 1)
        noise = F.interpolate(torch.randn(1, 2, height // 16, width // 16, generator=g), size=(height, width),
                              mode="bilinear", align_corners=False)
        flow = torch.tensor(SHIFT).view(1, 2, 1, 1) + 0.5 * noise  # (1, 2, H, W)
    return Examples(models.configuration, first["image"], second["image"], layer, flow, first.get("features"),
                    second.get("features"), first.get("tokens"), second.get("tokens"))


def _pose_network(models: ExportModels) -> nn.Module:
    if models.configuration is Configuration.FULL:
        return wrappers.FullPoseNetworkGraph(models.decoder)
    return wrappers.FlowOnlyPoseNetworkGraph(models.decoder)


def _pose_network_inputs(ex: Examples) -> tuple[Tensor, ...]:
    if ex.configuration is Configuration.FULL:
        return ex.flow, ex.intrinsics, ex.tokens1, ex.tokens2
    return ex.flow, ex.intrinsics


@dataclass(frozen=True)
class GraphSpec:
    graph: Graph
    build: Callable[[ExportModels], nn.Module]  # the export module (wrappers.py)
    inputs: Callable[[Examples], tuple[Tensor, ...]]  # its example inputs, in contract order

    @property
    def file(self) -> str:
        return f"{self.graph.value}.onnx"

    def input_names(self, configuration: Configuration) -> tuple[str, ...]:
        return graph_inputs(self.graph, configuration)

    def output_names(self, configuration: Configuration) -> tuple[str, ...]:
        return graph_outputs(self.graph, configuration)

    def tolerance(self, output: str) -> float:
        return TOLERANCES[(self.graph, output)]


REGISTRY: dict[Graph, GraphSpec] = {
    Graph.FLOW_FEATURES: GraphSpec(Graph.FLOW_FEATURES, lambda m: wrappers.FlowFeaturesGraph(m.sea_raft),
                                   lambda ex: (ex.image1,)),
    Graph.FLOW: GraphSpec(Graph.FLOW, lambda m: wrappers.FlowGraph(m.sea_raft),
                          lambda ex: (ex.image1, ex.image2, ex.features1, ex.features2)),
    Graph.DINO: GraphSpec(Graph.DINO, lambda m: wrappers.DinoGraph(m.dino), lambda ex: (ex.image1,)),
    Graph.POSE_NETWORK: GraphSpec(Graph.POSE_NETWORK, _pose_network, _pose_network_inputs),
}


def graph_specs(configuration: Configuration, flow_source: FlowSource) -> tuple[GraphSpec, ...]:
    """The graphs of a model directory, in the contract's order."""
    return tuple(REGISTRY[g] for g in required_graphs(configuration, flow_source))
