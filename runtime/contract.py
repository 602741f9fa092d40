"""The I/O contract between the exporter and the runtime: graph names, tensor names, manifest keys.

One source of truth, torch-free, imported by both sides. Shapes are for batch 1 at the model's input
size H x W (480 x 640 for the official checkpoints); every graph is static in shape.

    flow_features  image (1,3,H,W) RGB float [0,255]           -> features (1,256,H/8,W/8)
    flow           image1, image2 (1,3,H,W), features1, features2 -> flow (1,2,H,W), pixels, t-1 -> t
    dino           image (1,3,H,W) RGB float [0,255]           -> tokens (1,384,h,w), h,w = 24,32 at 480x640
    decoder        flow (1,2,H,W), intrinsics (1,2,H,W) [, tokens_prev, tokens (1,384,h,w)]
                                                              -> motion (1,6) [, uncertainty (1,1,h,w)]

The graph named ``decoder`` is the whole pose network (ResNet on flow + intrinsics, deformable encoder,
pose decoder, heads), ``Graph.POSE_NETWORK`` in code. Its name and file (``decoder.onnx``) stay what the
first exports wrote, so existing model directories, the bundled model and their manifests remain valid.
Which graph feeds which, frame by frame, is ``runtime/graph_chain.py``; docs/export.md tells the contract.

``motion`` is [tx, ty, tz, rx, ry, rz] (translation, rotation vector) of frame t relative to frame t-1,
already multiplied by ``pose_std``, in the TartanAir NED camera frame (x forward, y right, z down).
"""

from __future__ import annotations

from enum import Enum

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = "mvoformer-model"
MANIFEST_VERSION = 1
OPSET = 18

MOTION_FRAME = "NED camera frame (x forward, y right, z down); motion of frame t in frame t-1"


class Configuration(str, Enum):
    FULL = "full"  # with the DINOv3 semantic branch
    FLOW_ONLY = "flow_only"  # stage 1 / the paper's flow-backbone ablation


class FlowSource(str, Enum):
    SEA_RAFT = "sea_raft"  # the flow_features + flow graphs in the model directory
    DIS = "dis"  # OpenCV's DIS optical flow computed by the runtime (no weights)


class Graph(str, Enum):
    FLOW_FEATURES = "flow_features"
    FLOW = "flow"
    DINO = "dino"
    POSE_NETWORK = "decoder"  # the whole pose network; the name existing model directories carry


GRAPH_FILES = {g: f"{g.value}.onnx" for g in Graph}

INPUTS = {
    Graph.FLOW_FEATURES: ("image",),
    Graph.FLOW: ("image1", "image2", "features1", "features2"),
    Graph.DINO: ("image",),
}
OUTPUTS = {
    Graph.FLOW_FEATURES: ("features",),
    Graph.FLOW: ("flow",),
    Graph.DINO: ("tokens",),
}
POSE_NETWORK_INPUTS = {
    Configuration.FULL: ("flow", "intrinsics", "tokens_prev", "tokens"),
    Configuration.FLOW_ONLY: ("flow", "intrinsics"),
}
POSE_NETWORK_OUTPUTS = {
    Configuration.FULL: ("motion", "uncertainty"),
    Configuration.FLOW_ONLY: ("motion",),
}


def graph_inputs(graph: Graph, configuration: Configuration) -> tuple[str, ...]:
    return POSE_NETWORK_INPUTS[configuration] if graph is Graph.POSE_NETWORK else INPUTS[graph]


def graph_outputs(graph: Graph, configuration: Configuration) -> tuple[str, ...]:
    return POSE_NETWORK_OUTPUTS[configuration] if graph is Graph.POSE_NETWORK else OUTPUTS[graph]


def required_graphs(configuration: Configuration, flow_source: FlowSource) -> tuple[Graph, ...]:
    """The graphs a model directory must hold for its configuration and flow source."""
    graphs = []
    if flow_source is FlowSource.SEA_RAFT:
        graphs += [Graph.FLOW_FEATURES, Graph.FLOW]
    if configuration is Configuration.FULL:
        graphs.append(Graph.DINO)
    graphs.append(Graph.POSE_NETWORK)
    return tuple(graphs)


# Manifest keys (manifest.json and each graph's metadata_props carry the same facts).
# {
#   "format": "mvoformer-model", "format_version": 1, "package_version": "0.1.0",
#   "configuration": "full" | "flow_only", "flow_source": "sea_raft" | "dis",
#   "input": {"height": 480, "width": 640, "channels": "RGB", "range": [0, 255]},
#   "tokens": {"height": 24, "width": 32, "dim": 384} | null,
#   "dino": {"variant": "vits16plus", "resize": [384, 512], "mean": [...], "std": [...]} | null,
#   "sea_raft": {"variant": "S", "iterations": 4} | null,
#   "dis": {"preset": "medium", ...} | null,
#   "pose_std": [0.13, 0.13, 0.13, 0.013, 0.013, 0.013], "motion_frame": MOTION_FRAME,
#   "opset": 18, "model_config": {...},
#   "checkpoints": {"mvoformer": {"file": "...", "sha256": "..."}, "sea_raft": ..., "dinov3": ...},
#   "graphs": {"decoder": {"file": "decoder.onnx", "sha256": "...", "inputs": {name: shape},
#              "outputs": {name: shape}}, ...}
# }
