"""Which graph feeds which, written once: the exported graphs chained frame by frame.

Per frame (computed when the frame arrives, kept for the pair it starts): ``flow_features`` (image ->
features) and ``dino`` (image -> tokens), each where the model has it. Per pair (t-1, t): ``flow`` from
image1, image2, features1, features2 (Sea-RAFT models; DIS models get their flow from the caller), then
the pose network from flow, intrinsics [, tokens_prev, tokens].

Parameterised by ``run(graph, feeds) -> {output name: value}``, so one wiring serves every executor:
onnxruntime sessions (`runtime.motion.network.NetworkMotion`), the torch modules of the reference pipeline
(`models.pipeline.TorchPipeline`), the exporter's example inputs (`export.registry.make_examples`) and the
profile of benchmarks/fps.py. Values are whatever ``run`` computes with (numpy arrays, torch tensors).
Numpy only at import: the runtime's rule.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import Any

from mvoformer.runtime.contract import Configuration, Graph

RunGraph = Callable[[Graph, dict[str, Any]], dict[str, Any]]
PER_FRAME = (Graph.FLOW_FEATURES, Graph.DINO)  # image -> features / tokens


class GraphChain:
    """``encode`` each frame once, then ``flow`` and ``pose`` per pair, through ``run``."""

    def __init__(self, graphs: Collection[Graph], configuration: Configuration, run: RunGraph) -> None:
        self.graphs = frozenset(graphs)
        self.configuration = Configuration(configuration)
        self.run = run

    def encode(self, image: Any) -> dict[str, Any]:
        """image (1, 3, H, W) RGB [0, 255] -> {"image", ["features" (1, 256, H/8, W/8)], ["tokens" (1, C, h, w)]}."""
        cache = {"image": image}
        for graph in PER_FRAME:
            if graph in self.graphs:
                cache.update(self.run(graph, {"image": image}))
        return cache

    def flow(self, prev: dict[str, Any], cur: dict[str, Any]) -> Any:
        """The flow graph on two encoded frames -> (1, 2, H, W) pixels, t-1 -> t."""
        feeds = {"image1": prev["image"], "image2": cur["image"], "features1": prev["features"],
                 "features2": cur["features"]}
        return self.run(Graph.FLOW, feeds)["flow"]

    def pose(self, prev: dict[str, Any], cur: dict[str, Any], flow: Any, layer: Any) -> dict[str, Any]:
        """The pose network on a pair's flow (1, 2, H, W) and intrinsics layer (1, 2, H, W) -> {"motion" (1, 6)
        [, "uncertainty" (1, 1, h, w)]}."""
        feeds = {"flow": flow, "intrinsics": layer}
        if self.configuration is Configuration.FULL:
            feeds.update(tokens_prev=prev["tokens"], tokens=cur["tokens"])
        return self.run(Graph.POSE_NETWORK, feeds)
