"""mvo-batch's use case: many sequences, one mvo-run each, on Ray (or in this process), with one report.

Reading order: options.py (`BatchOptions`), driver.py (`run_batch`), then what it uses: inputs.py,
listfile.py and sequence.py (INPUTS -> named sequences), task.py (`run_sequence`: one sequence through
mvo-run's `plan(...).execute(...)`; the run as JSON is ``runtime/run/record.py``), layout.py (--out: per-sequence folders
written whole, resumable), engines.py and ray_engine.py (where tasks run), progress.py, report.py. The
command line (``cli/batch.py``) only maps its arguments to `BatchOptions` and the result to an exit code.
"""
