"""Where ONNX Runtime spends each graph's time: its own profiler (``SessionOptions.enable_profiling``),
per node and per operator type, on the session options the runtime uses (``runtime.providers``).

Each graph runs ``1 + runs`` times on one real pair's inputs (computed by the graphs themselves, chained by
the runtime's `GraphChain`); the first run (allocations, kernel selection) is dropped by splitting the
trace at its ``model_run`` events.
Operator types are those of the optimised graph (``FusedConv``, ``FusedMatMul``, ...). numpy +
onnxruntime only.
"""

from __future__ import annotations

import json
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np
import onnxruntime as ort

from mvoformer.runtime.contract import Graph
from mvoformer.runtime.graph_chain import GraphChain
from mvoformer.runtime.model_dir import ModelSpec
from mvoformer.runtime.providers import resolve_providers, session_options

TOP = 10


def _feeds(spec: ModelSpec, images: tuple[np.ndarray, np.ndarray], layer: np.ndarray,
           sessions: dict[Graph, ort.InferenceSession]) -> dict[Graph, dict[str, np.ndarray]]:
    """Every graph's inputs for the pair (image1, image2), as the runtime's chain feeds them (the per-frame
    graphs' are those of image2)."""
    feeds: dict[Graph, dict[str, np.ndarray]] = {}

    def run(graph: Graph, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        feeds[graph] = inputs
        outputs = sessions[graph].run(None, inputs)
        return dict(zip((o.name for o in sessions[graph].get_outputs()), outputs))

    chain = GraphChain(sessions, spec.configuration, run)
    first, second = chain.encode(images[0]), chain.encode(images[1])
    if Graph.FLOW in sessions:
        flow = chain.flow(first, second)
    else:  # DIS models: any flow of the right shape costs the pose network the same
        flow = np.zeros((1, 2, *images[0].shape[-2:]), np.float32)
    chain.pose(first, second, flow, layer)
    return feeds


def _shapes(inputs: list[dict]) -> str:
    """The profiler's ``input_type_shape`` ([{"float": [4800, 9, 9, 4, 1]}, ...]) as "float[4800,9,9,4,1], ..."."""
    return ", ".join(f"{t}[{','.join(map(str, dims))}]" for item in inputs for t, dims in item.items())


def _summarise(trace: list[dict]) -> dict:
    """Per operator type and per node: milliseconds per run over every run after the session's first."""
    windows = sorted((e["ts"], e["ts"] + e["dur"]) for e in trace if e.get("name") == "model_run")[1:]
    per_op: dict[str, float] = defaultdict(float)
    per_node: dict[str, float] = defaultdict(float)
    node_op: dict[str, str] = {}
    node_shapes: dict[str, str] = {}
    count: dict[str, int] = defaultdict(int)
    for e in trace:
        if e.get("cat") != "Node" or not e.get("name", "").endswith("_kernel_time"):
            continue
        if not any(a <= e["ts"] < b for a, b in windows):
            continue
        op = e.get("args", {}).get("op_name", "?")
        name = e["name"][: -len("_kernel_time")]
        per_op[op] += e["dur"]
        per_node[name] += e["dur"]
        node_op[name] = op
        node_shapes[name] = _shapes(e.get("args", {}).get("input_type_shape", []))
        count[op] += 1
    total = sum(per_op.values())
    wall = sum(b - a for a, b in windows)
    ms = 1e-3 / max(len(windows), 1)
    ops = [{"op": op, "ms": us * ms, "share": us / total if total else 0.0, "nodes": count[op] // max(len(windows), 1)}
           for op, us in sorted(per_op.items(), key=lambda kv: -kv[1])]
    nodes = [{"node": n, "op": node_op[n], "ms": us * ms, "inputs": node_shapes[n]} for n, us in
             sorted(per_node.items(), key=lambda kv: -kv[1])[:TOP]]
    return {"runs": len(windows), "run_ms": wall * ms, "kernels_ms": total * ms, "ops": ops[:TOP], "top_nodes": nodes}


def profile_graphs(spec: ModelSpec, images: tuple[np.ndarray, np.ndarray], layer: np.ndarray, threads: int,
                   device: str = "cpu", runs: int = 3) -> dict[str, dict]:
    """{graph: summary} for every graph of the model directory (see ``_summarise``)."""
    providers = resolve_providers(device)
    with tempfile.TemporaryDirectory(prefix="mvoformer-fps-profile-") as tmp:
        sessions = {}
        for graph, path in spec.graphs.items():
            opts = session_options(threads)
            opts.enable_profiling = True
            opts.profile_file_prefix = str(Path(tmp) / graph.value)
            sessions[graph] = ort.InferenceSession(str(path), sess_options=opts, providers=providers)
        feeds = _feeds(spec, images, layer, sessions)
        out = {}
        for graph, session in sessions.items():
            for _ in range(runs + 1):
                session.run(None, feeds[graph])
            trace = json.loads(Path(session.end_profiling()).read_text())
            out[graph.value] = _summarise(trace)
    return out
