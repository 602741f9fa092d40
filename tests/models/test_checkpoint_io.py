"""The checkpoint I/O every loader shares: one error hierarchy, one strict diff, one key listing."""

import pytest

torch = pytest.importorskip("torch")

from mvoformer.models import checkpoint_error  # noqa: E402
from mvoformer.models.state_dict import StateDictDiff, diff_state_dict, listing  # noqa: E402
from mvoformer.models.weights_file import WeightsFileError, load_weights_file  # noqa: E402

save_file = pytest.importorskip("safetensors.torch").save_file


def test_every_loader_raises_one_checkpoint_error():
    from mvoformer.models import checkpoint_format, dinov3, mvoformer, sea_raft, training, weights_file
    from mvoformer.models.mvoformer import checkpoint as mvoformer_checkpoint

    base = checkpoint_error.CheckpointError
    assert issubclass(base, ValueError)  # the CLIs print ValueErrors as one line, exit 2
    # The names each package exported before the hierarchy existed still import, as the one class ...
    assert sea_raft.CheckpointError is dinov3.CheckpointError is mvoformer.CheckpointError is base
    assert mvoformer_checkpoint.CheckpointError is base
    # ... or as subclasses where callers tell the cases apart.
    for sub in (training.TrainingCheckpointError, weights_file.WeightsFileError, checkpoint_format.ConfigError):
        assert issubclass(sub, base) and sub is not base
    error = weights_file.WeightsFileError("dir/x.pth", "no such file")
    assert str(error) == "dir/x.pth: no such file" and error.reason == "no such file"


def test_listing_names_the_first_keys_and_counts_the_rest():
    assert listing([]) == ""
    assert listing(["a", "b"]) == "a, b"
    assert listing([f"k{i}" for i in range(7)]) == "k0, k1, k2, k3 (+3 more)"
    assert listing(iter("xyz"), limit=1) == "x (+2 more)"


def test_diff_names_missing_unexpected_misshaped_and_non_tensors_in_one_line():
    expected = {"a.weight": (2, 3), "a.bias": (2,), "b.weight": (4,), "c": ()}
    state = {"a.weight": torch.zeros(3, 2), "a.bias": [0.0, 0.0], "c": torch.tensor(1), "x.weight": torch.zeros(1)}
    diff = diff_state_dict(state, expected)
    assert diff and diff.missing == ("b.weight",) and diff.unexpected == ("x.weight",)
    assert diff.misshaped == (("a.weight", (3, 2), (2, 3)), ("a.bias", "list", (2,)))
    assert diff.describe() == ("missing 1: b.weight; unexpected 1: x.weight; "
                               "mis-shaped 2: a.weight (3, 2) != (2, 3), a.bias list != (2,)")
    assert "\n" not in diff.describe()


def test_diff_against_a_model_state_and_a_dtype_rule():
    own = torch.nn.BatchNorm1d(3).state_dict()  # weight, bias, running_mean, running_var, num_batches_tracked
    assert not diff_state_dict(own, own) and diff_state_dict(own, own).describe() == ""
    state = {**own, "running_mean": own["running_mean"].long()}
    assert not diff_state_dict(state, own)  # dtypes are checked only when the loader asks
    floats = diff_state_dict(state, own, dtype_ok=lambda k, v: k == "num_batches_tracked" or v.is_floating_point())
    assert floats.wrong_dtype == (("running_mean", torch.int64),)
    assert floats.describe() == "wrong dtype 1: running_mean torch.int64"


def test_diff_lists_at_most_four_keys_per_problem():
    diff = StateDictDiff(missing=tuple(f"m{i}" for i in range(6)), unexpected=("u",))
    assert diff.describe() == "missing 6: m0, m1, m2, m3 (+2 more); unexpected 1: u"
    assert diff.describe(limit=6) == "missing 6: m0, m1, m2, m3, m4, m5; unexpected 1: u"
    assert not StateDictDiff()


def test_full_means_dinov3_weights_never_the_semantic_block_alone():
    from mvoformer.models.mvoformer import MVOFormerConfig, random_official_state
    from mvoformer.models.mvoformer.configuration import detect_configuration, holds_dinov3, holds_semantic_block
    from mvoformer.runtime.contract import Configuration

    # A stage-1 file as the official builder saves it: flow-only, the motion-semantic block registered anyway.
    stage1 = random_official_state(MVOFormerConfig.tiny(semantic=False), semantic_block=True)
    assert holds_semantic_block(stage1) and not holds_dinov3(stage1)
    assert detect_configuration(stage1) is Configuration.FLOW_ONLY
    assert detect_configuration(stage1, dinov3_given=True) is Configuration.FULL
    full = {**stage1, "dinov3.dinov3.cls_token": torch.zeros(1, 1, 16)}
    assert holds_dinov3(full) and detect_configuration(full) is Configuration.FULL


def test_safetensors_files_read_back_every_dtype(tmp_path):
    g = torch.Generator().manual_seed(0)
    tensors = {
        "f32": torch.randn(3, 4, generator=g),
        "f16": torch.randn(5, generator=g).half(),
        "bf16": torch.randn(2, 3, generator=g).bfloat16(),
        "f64": torch.randn(2, generator=g).double(),
        "i64_scalar": torch.tensor(12345678901),
        "i32": torch.arange(6, dtype=torch.int32).view(2, 3),
        "u8": torch.arange(7, dtype=torch.uint8),
        "bool": torch.tensor([True, False, True]),
        "empty": torch.zeros(0, 4),
        "strided": torch.randn(4, 6, generator=g)[:, ::2].contiguous(),  # the package writes contiguous tensors
    }
    path = tmp_path / "x.safetensors"
    save_file(tensors, path, metadata={"format": "pt"})
    back = load_weights_file(path)
    assert set(back) == set(tensors)  # the file's order is the package's (by dtype), loaders do not rely on it
    for k, v in tensors.items():
        assert back[k].dtype == v.dtype and back[k].shape == v.shape and torch.equal(back[k], v), k


@pytest.mark.parametrize("damage", [
    lambda raw: raw[:-4],  # truncated data: the offsets point past the end
    lambda raw: raw[:8] + b"x" + raw[9:],  # the header is no JSON
    lambda raw: (10**9).to_bytes(8, "little") + raw[8:],  # a header length larger than the file
    lambda raw: raw[:3],  # no header at all
], ids=["truncated", "bad-json", "bad-length", "short"])
def test_a_malformed_safetensors_file_is_one_line_naming_it(tmp_path, damage):
    path = tmp_path / "x.safetensors"
    save_file({"a": torch.zeros(4)}, path)
    path.write_bytes(damage(path.read_bytes()))
    with pytest.raises(WeightsFileError, match=r"x\.safetensors: not a readable checkpoint \(not valid safetensors: ") as info:
        load_weights_file(path)
    assert "\n" not in str(info.value) and isinstance(info.value, checkpoint_error.CheckpointError)
    assert info.value.reason.startswith("not a readable checkpoint")
