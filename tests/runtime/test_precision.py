"""The precision a manifest gives each graph: read and checked by the runtime, refused where the providers
cannot run it (fp16 on the CPU), and the providers' options that follow it. Torch-free: the bundled model."""

from __future__ import annotations

import json
import shutil

import pytest

from mvoformer.runtime.contract import MANIFEST_NAME, Graph
from mvoformer.runtime.model_dir import DEFAULT_MODEL_DIR, ModelError, load_model_dir
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.precision import Precision, PrecisionError, check_providers
from mvoformer.runtime.providers import cache_dir, provider_options


def model_with_precision(tmp_path, value):
    """The bundled model with its decoder's manifest entry saying ``value`` (the graph file unchanged)."""
    target = tmp_path / "model"
    shutil.copytree(DEFAULT_MODEL_DIR, target)
    manifest = json.loads((target / MANIFEST_NAME).read_text())
    manifest["graphs"]["decoder"]["precision"] = {"numerics": value}
    (target / MANIFEST_NAME).write_text(json.dumps(manifest))
    return target


def test_a_manifest_without_precisions_is_fp32():
    assert "precision" not in json.loads((DEFAULT_MODEL_DIR / MANIFEST_NAME).read_text())["graphs"]["decoder"]
    assert load_model_dir().precisions == {Graph.POSE_NETWORK: Precision.FP32}


def test_the_precision_of_each_graph_is_read_and_an_unknown_one_refused(tmp_path):
    assert load_model_dir(model_with_precision(tmp_path / "a", "int8")).precisions[Graph.POSE_NETWORK] is Precision.INT8
    with pytest.raises(ModelError, match="graph 'decoder' has precision 'bf16', not one of fp32, fp16, int8"):
        load_model_dir(model_with_precision(tmp_path / "b", "bf16"))


def test_the_runtime_refuses_fp16_graphs_on_a_cpu_only_provider_list(tmp_path):
    model = model_with_precision(tmp_path, "fp16")
    with pytest.raises(ModelError) as error:
        Odometry(model, intrinsics=(300, 300, 160, 120), device="cpu")
    message = str(error.value)
    assert "\n" not in message and "decoder.onnx is fp16" in message and "CPUExecutionProvider" in message
    assert "CUDAExecutionProvider" in message  # says what would run it


def test_fp16_runs_where_a_gpu_provider_leads_and_int8_everywhere():
    check_providers({"decoder.onnx": Precision.FP16}, ["TensorrtExecutionProvider", "CUDAExecutionProvider"])
    check_providers({"decoder.onnx": Precision.FP16}, ["CUDAExecutionProvider", "CPUExecutionProvider"])
    check_providers({"decoder.onnx": Precision.INT8, "flow.onnx": Precision.FP32}, ["CPUExecutionProvider"])
    with pytest.raises(PrecisionError, match="dino.onnx, flow.onnx are fp16"):
        check_providers({"flow.onnx": Precision.FP16, "dino.onnx": Precision.FP16}, ["OpenVINOExecutionProvider"])


def test_tensorrt_gets_an_engine_cache_and_the_graphs_precision(tmp_path, monkeypatch):
    monkeypatch.setenv("MVOFORMER_CACHE", str(tmp_path / "cache"))
    assert cache_dir() == tmp_path / "cache"
    chain = ["TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider"]
    for precision, fp16, int8 in ((Precision.FP32, "False", "False"), (Precision.FP16, "True", "False"),
                                  (Precision.INT8, "False", "True")):
        (trt, options), cuda, cpu = provider_options(chain, precision)
        assert trt == "TensorrtExecutionProvider" and (cuda, cpu) == tuple(chain[1:])
        assert options["trt_engine_cache_enable"] == options["trt_timing_cache_enable"] == "True"
        assert options["trt_engine_cache_path"] == str(tmp_path / "cache" / "tensorrt")
        assert (options["trt_fp16_enable"], options["trt_int8_enable"]) == (fp16, int8)
    assert (tmp_path / "cache" / "tensorrt").is_dir()
    ((openvino, ov_options),) = provider_options(["OpenVINOExecutionProvider"])
    assert ov_options == {"cache_dir": str(tmp_path / "cache" / "openvino")}
    assert provider_options(["CPUExecutionProvider"], Precision.INT8) == ["CPUExecutionProvider"]
