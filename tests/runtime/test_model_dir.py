"""A model directory is untrusted input: every manifest field is validated with one line naming it, graph files
are plain files inside the directory, and each graph's own metadata must agree with the manifest."""

from __future__ import annotations

import hashlib
import json
import os
import shutil

import pytest

from mvoformer.runtime.model_dir import DEFAULT_MODEL_DIR, ModelError, load_model_dir
from mvoformer.runtime.onnx_metadata import read_metadata_props


@pytest.fixture
def model(tmp_path):
    """A copy of the bundled model (flow-only, DIS flow, one decoder.onnx graph, 240x320)."""
    return shutil.copytree(DEFAULT_MODEL_DIR, tmp_path / "model")


def edit_manifest(model, change):
    manifest = json.loads((model / "manifest.json").read_text())
    change(manifest)
    (model / "manifest.json").write_text(json.dumps(manifest))
    return model


def refused(model, *fragments):
    with pytest.raises(ModelError) as error:
        load_model_dir(model)
    message = str(error.value)
    assert "\n" not in message and all(f in message for f in fragments), message
    return message


def setter(path, value):
    """A manifest change that sets (or, for ``...``, deletes) the entry at a key path."""

    def change(manifest):
        *parents, last = path
        node = manifest
        for key in parents:
            node = node[key]
        if value is ...:
            del node[last]
        else:
            node[last] = value

    return change


def test_the_bundled_model_loads(model):
    spec = load_model_dir(model)
    assert spec.input_size == (240, 320) and [p.name for p in spec.files] == ["manifest.json", "decoder.onnx"]


@pytest.mark.parametrize("path, value, fragments", [
    (["graphs"], [], ("'graphs' must be an object",)),
    (["graphs"], ..., ("manifest has no 'graphs'",)),
    (["input"], None, ("'input' must be an object",)),
    (["input"], {"height": 240}, ("'input' needs positive integer height and width",)),
    (["input"], {"height": "240", "width": 320}, ("'input' needs positive integer height and width",)),
    (["input"], {"height": True, "width": 320}, ("'input' needs positive integer height and width",)),
    (["input"], {"height": 128, "width": 160}, ("graph 'decoder' input 'flow' [1, 2, 240, 320] does not match the "
                                                "manifest's input size 128x160",)),
    (["pose_std"], [1, 2], ("'pose_std' must be 6 positive numbers",)),
    (["pose_std"], [0.1] * 5 + [float("nan")], ("'pose_std' must be 6 positive numbers",)),
    (["pose_std"], "0.1", ("'pose_std' must be a list of 6 numbers",)),
    (["configuration"], 5, ("'configuration' must be a string",)),
    (["configuration"], "huge", ("'configuration' is 'huge', not one of full, flow_only",)),
    (["flow_source"], None, ("'flow_source' must be a string",)),
    (["format_version"], "1", ("manifest version \"1\" is not supported",)),
    (["format"], "onnx", ("not an mvoformer manifest",)),
    (["graphs", "decoder"], 5, ("graph 'decoder' must be an object",)),
    (["graphs", "decoder"], ..., ("the flow_only model needs the 'decoder' graph",)),
    (["graphs", "decoder", "file"], 123, ("graph 'decoder' file must be a file name inside the model directory",)),
    (["graphs", "decoder", "sha256"], "abc", ("graph 'decoder' sha256 must be 64 hex digits",)),
    (["graphs", "decoder", "sha256"], ..., ("graph 'decoder' sha256 must be 64 hex digits",)),
    (["graphs", "decoder", "inputs"], [], ("graph 'decoder' inputs must map names to shapes",)),
    (["graphs", "decoder", "inputs", "flow"], [1, 2, "x", 320], ("graph 'decoder' inputs must map names to shapes",)),
    (["graphs", "decoder", "outputs"], {"pose": [1, 6]}, ("graph 'decoder' outputs ('pose',) differ from the "
                                                          "contract's ('motion',)",)),
    (["dis"], 5, ("'dis' must be an object or null",)),
    (["dis", "preset"], "warp", ("'dis' preset must be one of ultrafast, fast, medium",)),
    (["dis", "finest_scale"], "x", ("'dis' finest_scale must be a whole number or null",)),
    (["checkpoints"], 5, ("'checkpoints' must be an object",)),
])
def test_each_manifest_field_is_validated(model, path, value, fragments):
    refused(edit_manifest(model, setter(path, value)), "manifest.json", *fragments)


@pytest.mark.parametrize("text, fragment", [
    ("{", "not valid JSON"), ("[]", "not an mvoformer manifest"), ("[" * 100000 + "]" * 100000, "not valid JSON"),
    ("\udcff", "not valid JSON"),
])
def test_a_manifest_that_is_no_json_object(model, text, fragment):
    (model / "manifest.json").write_bytes(text.encode("utf-8", "surrogateescape"))
    refused(model, fragment)


def test_a_manifest_far_too_large_or_not_a_plain_file(model, tmp_path):
    (model / "manifest.json").write_bytes(b" " * (2 << 20))
    refused(model, "bytes is no manifest")
    (model / "manifest.json").unlink()
    (model / "manifest.json").symlink_to(DEFAULT_MODEL_DIR / "manifest.json")
    refused(model, "the manifest must be a plain file in the model directory")


@pytest.mark.parametrize("name", ["../decoder.onnx", "/etc/passwd", "sub/decoder.onnx", "", ".", "..",
                                  "..\\decoder.onnx"])
def test_a_graph_file_is_a_name_in_the_directory(model, name):
    refused(edit_manifest(model, setter(["graphs", "decoder", "file"], name)),
            "graph 'decoder' file must be a file name inside the model directory")


def test_a_graph_file_is_no_link_or_folder(model, tmp_path):
    outside = shutil.copy(model / "decoder.onnx", tmp_path / "elsewhere.onnx")
    (model / "decoder.onnx").unlink()
    (model / "decoder.onnx").symlink_to(outside)  # same bytes, same hash: still refused
    refused(model, "decoder.onnx: a graph file must be a plain file in the model directory, not a link")
    (model / "decoder.onnx").unlink()
    (model / "decoder.onnx").mkdir()
    refused(model, "not a folder")
    os.rmdir(model / "decoder.onnx")
    refused(model, "graph file decoder.onnx is missing")


def rewrite_metadata(model, change):
    """decoder.onnx with its metadata_props changed by ``change(dict)``, its sha256 put in the manifest."""
    onnx = pytest.importorskip("onnx")
    proto = onnx.load(str(model / "decoder.onnx"))
    props = {p.key: p.value for p in proto.metadata_props}
    change(props)
    del proto.metadata_props[:]
    onnx.helper.set_model_props(proto, props)
    onnx.save(proto, str(model / "decoder.onnx"))
    sha = hashlib.sha256((model / "decoder.onnx").read_bytes()).hexdigest()
    return edit_manifest(model, setter(["graphs", "decoder", "sha256"], sha))


@pytest.mark.parametrize("key, value, fragment", [
    ("graph", "dino", "its metadata names it graph 'dino', the manifest lists it as 'decoder'"),
    ("configuration", "full", "its metadata's 'configuration' differs from the manifest's"),
    ("input", json.dumps({"height": 480, "width": 640, "channels": "RGB", "range": [0, 255]}),
     "its metadata's 'input' differs from the manifest's"),
    ("checkpoints", json.dumps({"mvoformer": {"file": "other.pt", "sha256": "1" * 64}}),
     "its metadata's 'checkpoints' differs from the manifest's"),
    ("checkpoints", ..., "its metadata's 'checkpoints' differs from the manifest's"),
])
def test_a_graph_of_another_export_is_refused_by_its_metadata(model, key, value, fragment):
    """A valid graph with the contract's tensor names and its own hash in the manifest still says what it is."""
    refused(rewrite_metadata(model, setter([key], value)), "decoder.onnx", fragment)


def test_a_graph_without_metadata_or_not_onnx(model):
    refused(rewrite_metadata(model, lambda props: props.clear()), "has no metadata_props: not a graph written by "
                                                                 "mvo-export")
    (model / "decoder.onnx").write_bytes(b"not a protobuf" * 10)
    sha = hashlib.sha256((model / "decoder.onnx").read_bytes()).hexdigest()
    refused(edit_manifest(model, setter(["graphs", "decoder", "sha256"], sha)), "decoder.onnx: not an ONNX file")


def test_metadata_is_read_without_the_onnx_package():
    onnx = pytest.importorskip("onnx")
    path = DEFAULT_MODEL_DIR / "decoder.onnx"
    expected = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
    assert read_metadata_props(path) == expected and expected["graph"] == "decoder"


def test_a_graph_that_passes_the_manifest_but_not_onnxruntime(model):
    """Metadata as mvo-export writes it around no graph at all: onnxruntime's refusal is one line too."""
    onnx = pytest.importorskip("onnx")
    from mvoformer.runtime.motion.network import NetworkMotion

    props = read_metadata_props(model / "decoder.onnx")
    empty = onnx.ModelProto()
    onnx.helper.set_model_props(empty, props)
    (model / "decoder.onnx").write_bytes(empty.SerializeToString())
    sha = hashlib.sha256((model / "decoder.onnx").read_bytes()).hexdigest()
    spec = load_model_dir(edit_manifest(model, setter(["graphs", "decoder", "sha256"], sha)))
    with pytest.raises(ModelError, match="onnxruntime cannot load the model"):
        NetworkMotion(spec, "cpu")
