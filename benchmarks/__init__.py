"""The project's benchmarks, run from the repository root (not installed with the package):

    python -m benchmarks.accuracy     the accuracy table: the default model beside the classical baseline
    python -m benchmarks.fps          ORT runtime against the official-style torch pipeline, 480x640
    python -m benchmarks.classical    the classical baseline on any input, with mvo-run's outputs

Each writes a JSON record into benchmarks/results/ with its provenance (`_common.provenance`). The
runtime is used as users use it; nothing here reimplements it.
"""
