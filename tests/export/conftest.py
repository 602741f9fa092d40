"""Tiny exported model directories shared by the export tests (each exported once per session)."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")
pytest.importorskip("onnx")
pytest.importorskip("onnxscript")

from mvoformer.runtime.contract import Configuration, FlowSource  # noqa: E402

from tests.support.tiny_models import one_torch_thread, tiny_model_dir, tiny_models  # noqa: E402


@pytest.fixture(autouse=True)
def torch_threads():
    """Tiny models on one torch thread (see tests/support/tiny_models.py); full-size tests override this."""
    with one_torch_thread():
        yield


def _tiny(tmp_path_factory, configuration: Configuration, flow_source: FlowSource):
    directory = tiny_model_dir(tmp_path_factory.mktemp("tiny"), configuration, flow_source)
    return tiny_models(configuration, flow_source), directory


@pytest.fixture(scope="session")
def tiny_full(tmp_path_factory):
    """(ExportModels, model directory): full configuration, Sea-RAFT flow (flow_features, flow, dino, decoder)."""
    return _tiny(tmp_path_factory, Configuration.FULL, FlowSource.SEA_RAFT)


@pytest.fixture(scope="session")
def tiny_dis(tmp_path_factory):
    """(ExportModels, model directory): flow-only configuration, DIS flow (decoder only)."""
    return _tiny(tmp_path_factory, Configuration.FLOW_ONLY, FlowSource.DIS)


@pytest.fixture(params=["tiny_full", "tiny_dis"])
def tiny(request):
    """Both cases in turn: every graph kind, both decoder configurations, both flow sources."""
    return request.getfixturevalue(request.param)
