"""Reduced-precision model directories (export/reduce.py) from the tiny exports: each reduced graph against
its fp32 graph within REDUCED_TOLERANCES, what the manifest records, the int8 speed rule, and the runtime
running int8 and refusing fp16 on the CPU. Calibrated on a KITTI-layout clip of the tests' own frames."""

from __future__ import annotations

import json

import cv2
import numpy as np
import onnx
import pytest

from mvoformer.export import fp16
from mvoformer.export.calibration import calibrate
from mvoformer.export.exporter import ExportError
from mvoformer.export.graph_speed import Speed
from mvoformer.export.manifest import facts_from_metadata, facts_of
from mvoformer.export.onnx_io import check_ops, read_metadata
from mvoformer.export.parity import parity
from mvoformer.export.precision_plan import INT8_CANDIDATES, MIN_SPEEDUP
from mvoformer.export.reduce import Candidate, _choose, reduce_model_dir
from mvoformer.export.registry import REDUCED_PIPELINE_TOLERANCE, REDUCED_TOLERANCES, graph_specs
from mvoformer.runtime.contract import MANIFEST_NAME, OPSET, Configuration, FlowSource, Graph
from mvoformer.runtime.machine import cpu_flags
from mvoformer.runtime.model_dir import ModelError, load_model_dir, sha256_file
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.precision import Precision
from mvoformer.runtime.providers import create_session

from tests.support.clip import CLIP_SIZE, FOCAL, write_kitti_clip

PAIRS = 4


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    return write_kitti_clip(tmp_path_factory.mktemp("calibration") / "clip")


@pytest.fixture(scope="module")
def int8_full(tiny_full, clip, tmp_path_factory):
    """The tiny full model in int8 without the speed check: the most quantised candidate of every graph."""
    out = tmp_path_factory.mktemp("int8") / "model"
    return out, reduce_model_dir(tiny_full[1], out, Precision.INT8, clip, PAIRS, threads=2, speed_check=False)


@pytest.fixture(scope="module")
def fp16_full(tiny_full, clip, tmp_path_factory):
    out = tmp_path_factory.mktemp("fp16") / "model"
    return out, reduce_model_dir(tiny_full[1], out, Precision.FP16, clip, PAIRS, threads=2)


def test_every_graph_output_has_a_reduced_tolerance():
    for precision in (Precision.INT8, Precision.FP16):
        for configuration, flow_source in ((Configuration.FULL, FlowSource.SEA_RAFT), (Configuration.FLOW_ONLY, FlowSource.DIS)):
            for spec in graph_specs(configuration, flow_source):
                for name in spec.output_names(configuration):
                    assert (precision, spec.graph, name) in REDUCED_TOLERANCES


@pytest.mark.parametrize("which", ["int8_full", "fp16_full"])
def test_each_reduced_graph_equals_its_fp32_graph_within_tolerance_on_other_frames(which, tiny_full, request):
    """Frames the calibration never saw (the clip's other pairs): the CPU numbers of each graph (the fp16
    emulation for fp16 graphs) against fp32, and the fp16 graph itself where the CPU provider runs it."""
    out, report = request.getfixturevalue(which)
    precision = Precision(report.reduction["precision"])
    fp32 = load_model_dir(tiny_full[1])
    held_out = calibrate(fp32, report.reduction["calibration"]["folder"], pairs=7, threads=2)
    spec = load_model_dir(out)
    for graph, path in spec.graphs.items():
        assert spec.precisions[graph] is precision
        files = [path]
        if precision is Precision.FP16:
            emulated = out.parent / f"{graph.value}.emulated.onnx"
            onnx.save(fp16.emulate(onnx.load(str(path))), str(emulated))
            files.append(emulated)  # the CPU runs the fp16 graph by casting islands to fp32: both are checked
        for file in files:
            session = create_session(file, "cpu", threads=2)
            for name in [o.name for o in session.get_outputs()]:
                got = np.stack([session.run([name], f)[0] for f in held_out.feeds[graph]])
                want = np.stack([o[name] for o in held_out.outputs[graph]])
                p = parity(got, want)
                print(f"{precision.value} {file.name}.{name}: {p.describe()}")
                assert p.scale > 0 and p.within(REDUCED_TOLERANCES[(precision, graph, name)]), (file.name, name)


def test_the_manifest_records_precision_deviation_calibration_and_the_fp32_source(int8_full, tiny_full, clip):
    out, report = int8_full
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    source = json.loads((tiny_full[1] / MANIFEST_NAME).read_text())
    assert facts_of(manifest) == facts_of(source)  # the model is the same one
    reduction = manifest["reduction"]
    assert reduction["precision"] == "int8" and "QDQ" in reduction["scheme"] and reduction["speed_check"] is False
    assert reduction["calibration"]["folder"] == str(clip) and reduction["calibration"]["layout"] == "kitti"
    assert len(reduction["calibration"]["pairs"]) == PAIRS and len(reduction["calibration"]["sha256"]) == 64
    assert reduction["machine"]["cpu_flags"] == cpu_flags() and reduction["end_to_end"]["pairs"] == PAIRS
    assert 0 < reduction["end_to_end"]["motion"]["rel"] <= REDUCED_PIPELINE_TOLERANCE[Precision.INT8]
    assert reduction["end_to_end"]["within_tolerance"] is True
    for name, entry in manifest["graphs"].items():
        graph = Graph(name)
        record = entry["precision"]
        assert record["numerics"] == "int8" and record["fp32_sha256"] == source["graphs"][name]["sha256"]
        assert tuple(record["quantised_ops"]) == INT8_CANDIDATES[graph][-1]  # no speed check: the most quantised
        assert len(record["int8_candidates"]) == len(INT8_CANDIDATES[graph])
        assert entry["sha256"] == sha256_file(out / entry["file"]) != record["fp32_sha256"]
        for output, p in record["deviation"].items():
            assert 0 < p["rel"] <= REDUCED_TOLERANCES[(Precision.INT8, graph, output)]
        model = onnx.load(str(out / entry["file"]))
        check_ops(model)  # standard domains only, no forbidden op
        assert [(o.domain, o.version) for o in model.opset_import] == [("", OPSET)]
        assert {n.op_type for n in model.graph.node} >= {"QuantizeLinear", "DequantizeLinear"}
        meta = facts_from_metadata(read_metadata(out / entry["file"]))
        assert meta.pop("precision") == "int8" and meta.pop("graph") == name
        assert {k: v for k, v in meta.items() if k not in ("inputs", "outputs")} == facts_of(manifest)


def test_fp16_keeps_float32_io_and_the_gather_coordinates_in_fp32(fp16_full):
    out, report = fp16_full
    model = onnx.load(str(out / "decoder.onnx"))
    float32 = onnx.TensorProto.FLOAT
    assert all(v.type.tensor_type.elem_type == float32 for v in [*model.graph.input, *model.graph.output])
    types = {v.name: v.type.tensor_type.elem_type for v in onnx.shape_inference.infer_shapes(model).graph.value_info}
    floors = [n for n in model.graph.node if n.op_type == "Floor"]
    assert floors and all(types[n.input[0]] == float32 for n in floors)  # sampling positions never in fp16
    assert any(t == onnx.TensorProto.FLOAT16 for t in types.values())
    assert report.reduction["end_to_end"]["motion"]["rel"] <= REDUCED_PIPELINE_TOLERANCE[Precision.FP16]
    assert report.reduction["end_to_end"]["rotation_difference_deg"]["max"] < 0.01


def test_the_runtime_runs_int8_and_refuses_fp16_on_the_cpu(int8_full, fp16_full, clip):
    k = (FOCAL, FOCAL, CLIP_SIZE[1] / 2, CLIP_SIZE[0] / 2)
    vo = Odometry(int8_full[0], intrinsics=k, device="cpu", backend="none")
    (first,), (second,) = (vo.track(cv2.imread(str(clip / "image_2" / f"{i:06d}.png"))) for i in (0, 1))
    assert first.motion is None and np.isfinite(second.motion).all() and np.abs(second.motion).max() > 0
    with pytest.raises(ModelError, match="fp16, which needs a GPU provider"):
        Odometry(fp16_full[0], intrinsics=(FOCAL, FOCAL, 80, 64), device="cpu")


def test_int8_is_kept_only_where_every_round_measured_it_faster():
    def candidate(ops, within, *ratios):
        speed = Speed(1.0, 1.0, 1.0, 1.0, ratios, 6) if ratios else None
        return Candidate(ops, {}, within, speed), ops

    slow, fast = candidate(("Conv",), True, 0.9, 0.95), candidate(("Conv", "Gemm"), True, 1.4, 1.5)
    noisy, off = candidate(("Conv", "Gemm", "MatMul"), True, 0.98, 1.6, 1.7), candidate(("Gemm",), False)
    assert _choose([slow, fast, noisy], speed_check=True) is fast
    assert _choose([slow, noisy], speed_check=True) is None  # a median of 1.6 with one round slower: noise
    assert _choose([candidate(("Conv",), True, 1.04, 1.04)], speed_check=True) is None  # below MIN_SPEEDUP
    assert MIN_SPEEDUP > 1.04
    assert _choose([slow, noisy, off], speed_check=False) is noisy  # the most quantised within tolerance
    assert _choose([off], speed_check=False) is None


def test_a_dis_model_is_reduced_with_the_speed_check(tiny_dis, clip, tmp_path):
    report = reduce_model_dir(tiny_dis[1], tmp_path / "m", Precision.INT8, clip, PAIRS, threads=2)
    (result,) = report.graphs
    record = result.record
    assert len(record["int8_candidates"]) == len(INT8_CANDIDATES[Graph.POSE_NETWORK])
    timed = [c for c in record["int8_candidates"] if c["within_tolerance"]]
    assert timed and all(c["speed"]["runs"] == 12 and len(c["speed"]["round_ratios"]) == 4 for c in timed)
    if result.precision is Precision.INT8:  # whichever this CPU measured, the record must say why
        assert record["speed"]["speedup_cpu_time"] >= MIN_SPEEDUP and record["speed"]["consistent"]
    else:
        assert "faster" in record["why"] and load_model_dir(tmp_path / "m").precisions[Graph.POSE_NETWORK] is Precision.FP32
        assert sha256_file(tmp_path / "m" / "decoder.onnx") == sha256_file(tiny_dis[1] / "decoder.onnx")


def test_what_cannot_be_reduced_is_refused_in_one_line(int8_full, tiny_dis, clip, tmp_path):
    with pytest.raises(ExportError, match="already reduced"):
        reduce_model_dir(int8_full[0], tmp_path / "a", Precision.INT8, clip)
    with pytest.raises(ExportError, match="nothing to reduce"):
        reduce_model_dir(tiny_dis[1], tmp_path / "b", Precision.FP32, clip)
    with pytest.raises(ExportError, match="is the fp32 model itself"):
        reduce_model_dir(tiny_dis[1], tiny_dis[1], Precision.INT8, clip, force=True)
    from mvoformer.export.calibration import CalibrationError

    with pytest.raises(CalibrationError, match="--calibration-frames .*not a known layout"):
        reduce_model_dir(tiny_dis[1], tmp_path / "c", Precision.INT8, tmp_path)


def test_the_edge_layers_are_the_first_and_last_on_every_path_residual_streams_included():
    """x -> conv1 -> relu -> conv2 -> add(relu) -> conv3 -> y, and conv4 on x alone to a second output: conv2
    sits behind conv1 and before conv3 on every path, though the residual add bypasses it."""
    from onnx import TensorProto, helper

    from mvoformer.export.int8 import edge_layers

    w = [helper.make_tensor(f"w{i}", TensorProto.FLOAT, [1, 1, 1, 1], [1.0]) for i in range(5)]
    nodes = [helper.make_node("Conv", ["x", "w1"], ["a"], name="conv1"), helper.make_node("Relu", ["a"], ["b"], name="relu"),
             helper.make_node("Conv", ["b", "w2"], ["c"], name="conv2"), helper.make_node("Add", ["c", "b"], ["d"], name="add"),
             helper.make_node("Conv", ["d", "w3"], ["y"], name="conv3"), helper.make_node("Conv", ["x", "w4"], ["z"], name="conv4")]
    vi = lambda n: helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 1, 4, 4])  # noqa: E731
    model = helper.make_model(helper.make_graph(nodes, "g", [vi("x")], [vi("y"), vi("z")], w))
    assert edge_layers(model, ("Conv",)) == ["conv1", "conv3", "conv4"]
    assert edge_layers(model, ("Relu",)) == []  # behind conv1 and before conv2/conv3
