"""Workers x threads within the cores: the defaults share the cores, more workers than fit are capped."""

from __future__ import annotations

import logging

import pytest

from mvoformer.runtime.batch.engines import plan_workers
from mvoformer.runtime.errors import InputError


@pytest.mark.parametrize("cores,node_cores,workers,threads,planned", [
    (2, 2, None, None, (2, 1)),  # a worker per core
    (2, 2, 1, None, (1, 2)),  # one worker gets every core
    (2, 2, None, 2, (1, 2)),
    (16, 8, None, 2, (8, 2)),  # a cluster of two 8-core machines
    (16, 8, 3, None, (3, 2)),  # threads: a share of one machine's cores
])
def test_plan(cores, node_cores, workers, threads, planned):
    assert plan_workers(cores, node_cores, workers, threads) == planned


def test_more_workers_than_fit_are_capped_and_said(caplog):
    with caplog.at_level(logging.INFO, logger="mvoformer"):
        assert plan_workers(2, 2, 4, 1) == (2, 1)
    assert "--workers 4 x --threads 1 is more than the 2 cores: 2 sequences run at once" in caplog.text


@pytest.mark.parametrize("workers,threads,message", [
    (0, None, "--workers must be at least 1, got 0"), (None, 0, "--threads must be at least 1, got 0"),
    (None, 3, "--threads 3 is more than the 2 cores of the largest machine"),
])
def test_bad_counts(workers, threads, message):
    with pytest.raises(InputError, match=message):
        plan_workers(2, 2, workers, threads)
