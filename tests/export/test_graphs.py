"""Each exported tiny graph: ORT CPU equals torch eager on new inputs (the tolerance table), the graph obeys
our rules (opset 18, checker, no GridSample / control flow / random / custom op, static shapes), and the
manifest and metadata say what the runtime checks."""

from __future__ import annotations

import json

import onnx

from mvoformer.export.manifest import facts_from_metadata, facts_of
from mvoformer.export.onnx_io import FORBIDDEN_OPS, read_metadata
from mvoformer.export.registry import TOLERANCES, graph_specs, make_examples
from mvoformer.runtime.contract import MANIFEST_NAME, OPSET, Configuration, graph_inputs, graph_outputs
from mvoformer.runtime.model_dir import load_model_dir, sha256_file
from mvoformer.runtime.providers import create_session

from tests.support.tiny_models import TINY_SIZE, model_dir_parity


def test_every_graph_and_output_matches_torch_within_the_tolerance_table(tiny):
    models, directory = tiny
    # Other frames than the ones traced and verified at export: the graph must not depend on them.
    results = model_dir_parity(models, directory, make_examples(models, *TINY_SIZE, seed=11), threads=2)
    assert list(results) == [(s.graph, name) for s in graph_specs(models.configuration, models.flow_source)
                             for name in s.output_names(models.configuration)]  # every graph, every output
    for (graph, name), p in results.items():
        print(f"{graph.value}.{name}: {p.describe()}")
        assert p.scale > 0, f"{graph.value}.{name} is all zeros: the parity check would be empty"
        assert p.within(TOLERANCES[(graph, name)]), f"{graph.value}.{name}: {p.describe()}"


def test_graphs_are_single_file_opset_18_checked_and_free_of_forbidden_ops(tiny):
    models, directory = tiny
    files = sorted(p.name for p in directory.iterdir())
    expected = sorted([MANIFEST_NAME] + [s.file for s in graph_specs(models.configuration, models.flow_source)])
    assert files == expected  # one .onnx per graph: no external-data side files
    for spec in graph_specs(models.configuration, models.flow_source):
        model = onnx.load(str(directory / spec.file))
        assert [(o.domain, o.version) for o in model.opset_import] == [("", OPSET)]
        onnx.checker.check_model(model, full_check=True)
        ops = {n.op_type for n in model.graph.node}
        assert not ops & FORBIDDEN_OPS
        assert {n.domain for n in model.graph.node} <= {""}
        assert not model.functions
        for value in [*model.graph.input, *model.graph.output]:
            assert all(d.HasField("dim_value") for d in value.type.tensor_type.shape.dim), value.name


def test_manifest_lists_contract_io_with_the_session_shapes_and_hashes(tiny):
    models, directory = tiny
    spec = load_model_dir(directory)  # the runtime's own checks: names, order, sha256
    manifest = json.loads((directory / MANIFEST_NAME).read_text())
    assert spec.configuration is models.configuration and spec.flow_source is models.flow_source
    assert spec.input_size == TINY_SIZE
    h, w = TINY_SIZE
    for graph, path in spec.graphs.items():
        entry = manifest["graphs"][graph.value]
        assert entry["sha256"] == sha256_file(path)
        session = create_session(path, "cpu", threads=2)
        assert {i.name: list(i.shape) for i in session.get_inputs()} == entry["inputs"]
        assert {o.name: list(o.shape) for o in session.get_outputs()} == entry["outputs"]
        assert tuple(entry["inputs"]) == graph_inputs(graph, models.configuration)
        assert tuple(entry["outputs"]) == graph_outputs(graph, models.configuration)
    shapes = {k: v for g in manifest["graphs"].values() for kind in ("inputs", "outputs") for k, v in g[kind].items()}
    assert shapes["flow"] == [1, 2, h, w] and shapes["intrinsics"] == [1, 2, h, w] and shapes["motion"] == [1, 6]
    if models.configuration is Configuration.FULL:
        t = manifest["tokens"]
        assert shapes["features"] == [1, 32, h // 8, w // 8]  # tiny Sea-RAFT: 2 * dim = 32 channels
        assert shapes["tokens"] == [1, t["dim"], t["height"], t["width"]] == [1, 16, 25, 32]
        assert shapes["uncertainty"] == [1, 1, 25, 32]
        assert manifest["dino"]["resize"] == [400, 512]
        assert manifest["sea_raft"] == {"variant": "custom", "iterations": 2, "config": manifest["sea_raft"]["config"]}
    else:
        assert manifest["tokens"] is None and manifest["dino"] is None and manifest["sea_raft"] is None
        assert manifest["dis"] == {"preset": "medium", "finest_scale": None, "variational_iterations": None}


def test_each_graph_carries_the_manifest_facts_in_its_metadata(tiny):
    models, directory = tiny
    manifest = json.loads((directory / MANIFEST_NAME).read_text())
    facts = facts_of(manifest)
    assert facts["opset"] == OPSET and facts["pose_std"] == [0.13, 0.13, 0.13, 0.013, 0.013, 0.013]
    assert facts["checkpoints"]["mvoformer"]["sha256"] == models.checkpoints["mvoformer"].sha256
    for name, entry in manifest["graphs"].items():
        meta = facts_from_metadata(read_metadata(directory / entry["file"]))
        assert meta.pop("graph") == name
        assert meta.pop("inputs") == entry["inputs"] and meta.pop("outputs") == entry["outputs"]
        assert meta.pop("precision") == entry["precision"]["numerics"] == "fp32"
        assert meta == facts


def test_the_flow_graph_transposes_no_correlation_window(tiny_full):
    """The window lookup gathers its cells in the order it returns them (models/sea_raft/corr.py): no
    Transpose of an (N, k, k) window per level and iteration, which were 4 % of the flow graph's time."""
    _, directory = tiny_full
    model = onnx.load(str(directory / "flow.onnx"))
    shapes = {v.name: [d.dim_value for d in v.type.tensor_type.shape.dim] for v in model.graph.value_info}
    transposed = [shapes.get(n.input[0]) for n in model.graph.node if n.op_type == "Transpose"]
    k = 2 * 4 + 1  # the tiny Sea-RAFT's radius 4
    assert transposed and all(s is not None for s in transposed)
    assert not [s for s in transposed if len(s) == 3 and s[1:] == [k, k]]
