"""mvo-batch on a local Ray that the test starts and stops: the issue's three-sequence check with two
workers, each task's outputs byte-equal to mvo-run's."""

from __future__ import annotations

import json

import pytest

from tests.support.batch_runs import broken_then_rerun

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def local_ray():
    """Two CPUs, no dashboard: the smallest start-up; mvo-batch uses this Ray and leaves it running."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_three_sequences_one_broken_then_rerun_on_ray(local_ray, mvo_batch, batch_list, tmp_path, mvo_run_outputs):
    broken_then_rerun(mvo_batch, batch_list, tmp_path / "out", mvo_run_outputs, "--workers", "2")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert {k: report["engine"][k] for k in ("name", "nodes", "workers", "threads")} == \
        {"name": "ray", "nodes": 1, "workers": 2, "threads": 1}
    assert ray.is_initialized()  # the batch did not shut down the caller's Ray
