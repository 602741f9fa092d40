"""The graph rules catch what they must (GridSample, control flow, custom ops, dynamic shapes), and the
exporter's output-directory and size rules."""

from __future__ import annotations

import json

import pytest
import torch
import torch.nn.functional as F
from onnx import TensorProto, helper

from mvoformer.export import onnx_io
from mvoformer.export.exporter import ExportError, check_output_dir, check_size, install_model_dir
from mvoformer.export.manifest import facts_from_metadata, metadata_props
from mvoformer.export.parity import parity
from mvoformer.runtime.contract import OPSET, Graph


class GridSampling(torch.nn.Module):
    def forward(self, feat, grid):
        return (F.grid_sample(feat, grid, align_corners=True),)


def test_a_grid_sample_graph_is_refused():
    args = (torch.rand(1, 2, 8, 8), torch.rand(1, 4, 4, 2) * 2 - 1)
    with pytest.raises(onnx_io.GraphError, match="forbidden ops GridSample"):
        onnx_io.export_graph(GridSampling(), args, ("feat", "grid"), ("out",))


class Scale(torch.nn.Module):
    def forward(self, x):
        return (2 * x + 1,)


def test_a_plain_graph_passes_with_the_pinned_opset_and_names():
    model, inputs, outputs = onnx_io.export_graph(Scale(), (torch.rand(1, 3, 4, 5),), ("x",), ("y",))
    assert [(o.domain, o.version) for o in model.opset_import] == [("", OPSET)]
    assert inputs == {"x": [1, 3, 4, 5]} and outputs == {"y": [1, 3, 4, 5]}


def _model(nodes, inputs, outputs, domains=(("", OPSET),)):
    graph = helper.make_graph(nodes, "g", inputs, outputs)
    return helper.make_model(graph, opset_imports=[helper.make_opsetid(d, v) for d, v in domains])


def _vi(name, shape):
    return helper.make_tensor_value_info(name, TensorProto.FLOAT, shape)


def test_control_flow_custom_ops_and_dynamic_shapes_are_refused():
    branch = helper.make_graph([helper.make_node("Identity", ["x"], ["z"])], "b", [], [_vi("z", [1])])
    with_if = _model([helper.make_node("If", ["c"], ["y"], then_branch=branch, else_branch=branch)],
                     [helper.make_tensor_value_info("c", TensorProto.BOOL, [])], [_vi("y", [1])])
    with pytest.raises(onnx_io.GraphError, match="forbidden ops If"):
        onnx_io.check_ops(with_if)
    custom = _model([helper.make_node("MSDeformAttn", ["x"], ["y"], domain="com.example")],
                    [_vi("x", [1])], [_vi("y", [1])], domains=(("", OPSET), ("com.example", 1)))
    with pytest.raises(onnx_io.GraphError, match="custom-domain ops com.example::MSDeformAttn"):
        onnx_io.check_ops(custom)
    with pytest.raises(onnx_io.GraphError, match="non-standard domains"):
        onnx_io.check_opset(custom)
    random = _model([helper.make_node("RandomUniformLike", ["x"], ["y"])], [_vi("x", [1])], [_vi("y", [1])])
    with pytest.raises(onnx_io.GraphError, match="forbidden ops RandomUniformLike"):
        onnx_io.check_ops(random)
    dynamic = _model([helper.make_node("Identity", ["x"], ["y"])], [_vi("x", ["batch", 3])], [_vi("y", ["batch", 3])])
    with pytest.raises(onnx_io.GraphError, match="input 'x' has a dynamic shape"):
        onnx_io.graph_io(dynamic)
    old = _model([helper.make_node("Identity", ["x"], ["y"])], [_vi("x", [1])], [_vi("y", [1])], domains=(("", 17),))
    with pytest.raises(onnx_io.GraphError, match="imports opset .* not 18"):
        onnx_io.check_opset(old)


def test_metadata_round_trips_through_a_saved_file(tmp_path):
    facts = {"format": "mvoformer-model", "opset": OPSET, "pose_std": [0.13, 0.013], "dino": None}
    model = _model([helper.make_node("Identity", ["x"], ["y"])], [_vi("x", [1])], [_vi("y", [1])])
    onnx_io.set_metadata(model, metadata_props(facts, Graph.POSE_NETWORK, {"x": [1]}, {"y": [1]}))
    onnx_io.save(model, tmp_path / "g.onnx")
    props = onnx_io.read_metadata(tmp_path / "g.onnx")
    assert props["format"] == "mvoformer-model" and json.loads(props["pose_std"]) == [0.13, 0.013]
    assert facts_from_metadata(props) == {**facts, "graph": "decoder", "inputs": {"x": [1]}, "outputs": {"y": [1]},
                                          "precision": "fp32"}


def test_output_directory_rules(tmp_path):
    check_output_dir(tmp_path / "new", force=False)
    (tmp_path / "empty").mkdir()
    check_output_dir(tmp_path / "empty", force=False)
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "notes.txt").write_text("keep me")
    with pytest.raises(ExportError, match=r"--out .*used is not empty \(notes.txt\): pass --force"):
        check_output_dir(tmp_path / "used", force=False)
    check_output_dir(tmp_path / "used", force=True)
    (tmp_path / "file").write_text("")
    with pytest.raises(ExportError, match="exists and is not a directory"):
        check_output_dir(tmp_path / "file", force=True)


def test_install_replaces_the_model_files_and_keeps_the_others(tmp_path):
    out, staging = tmp_path / "out", tmp_path / "staging"
    out.mkdir()
    staging.mkdir()
    for name in ("dino.onnx", "flow.onnx", "manifest.json", "notes.txt"):
        (out / name).write_text("old")
    for name in ("decoder.onnx", "manifest.json"):
        (staging / name).write_text("new")
    install_model_dir(staging, out)
    assert {p.name: p.read_text() for p in out.iterdir()} == {"decoder.onnx": "new", "manifest.json": "new",
                                                               "notes.txt": "old"}


@pytest.mark.parametrize("height, width", [(480, 644), (120, 160), (100, 640), (480, 100000), (4104, 640)])
def test_sizes_must_be_multiples_of_8_and_neither_tiny_nor_absurd(height, width):
    with pytest.raises(ExportError, match="must be a multiple of 8, from 128 to 4096"):
        check_size(height, width)
    check_size(4096, 128)  # the bounds themselves are fine


def test_parity_is_relative_to_the_output_scale():
    p = parity([[1.0, -200.0]], [[1.0, -200.02]])
    assert p.max_abs == pytest.approx(0.02) and p.scale == pytest.approx(200.02)
    assert p.rel == pytest.approx(1e-4, rel=1e-3)
    assert parity([0.0], [0.0]).rel == 0.0
    with pytest.raises(ValueError, match="shapes differ"):
        parity([1.0], [[1.0]])
    assert not parity([float("nan")], [1.0]).within(1.0)
