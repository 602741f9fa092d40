"""SemanticTokens exports to ONNX as one static-size graph with no branching or random ops, and ORT agrees."""

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

from mvoformer.models.dinov3 import VITS16PLUS, SemanticTokens, load_dinov3, random_state_dict  # noqa: E402


def test_tiny_semantic_tokens_export_and_run_in_onnxruntime(tmp_path):
    config = replace(VITS16PLUS, name="tiny", embed_dim=64, depth=2, num_heads=2)
    module = SemanticTokens(load_dinov3(random_state_dict(config, seed=3), config=config)).eval()
    image = torch.rand(1, 3, 480, 640, generator=torch.Generator().manual_seed(0)) * 255
    program = torch.onnx.export(module, (image,), dynamo=True, opset_version=18, external_data=False,
                                input_names=["image"], output_names=["tokens"], verbose=False)
    path = tmp_path / "tokens.onnx"
    program.save(str(path))
    model = onnx.load(str(path))
    ops = {node.op_type for node in model.graph.node}
    # tile -> If in the TorchScript exporter; eval mode must not carry the RoPE augmentation's RNG.
    assert not ops & {"If", "Loop", "Tile", "RandomUniform", "RandomUniformLike", "RandomNormal"}
    assert {"Resize", "Conv", "Sin", "Cos"} <= ops
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (tokens,) = session.run(None, {"image": image.numpy()})
    with torch.no_grad():
        expected = module(image).numpy()
    assert tokens.shape == (1, 64, 24, 32)
    np.testing.assert_allclose(tokens, expected, atol=1e-4, rtol=0)
