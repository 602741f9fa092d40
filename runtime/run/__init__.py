"""mvo-run's use case, in the runtime: options -> plan (every check) -> execute (stream, summary, evaluation).

Reading order: options.py (`RunOptions`), plan.py (`plan`, `RunPlan.header`, `RunPlan.execute`), then what
they use: inputs.py (frames, calibration, ground truth), outputs.py (path checks, the motions file),
loop.py (the tracking loop, Ctrl-C), report.py (progress, warnings, summary), evaluate.py (the final table
and plot). The command line (``cli/run.py``) only maps its arguments to `RunOptions` and the result to an
exit code.
"""
