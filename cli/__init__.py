"""Command-line tools: mvo-run, mvo-export, mvo-eval, mvo-train (typer)."""
