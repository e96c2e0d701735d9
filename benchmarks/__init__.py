"""Benchmarks: `python -m benchmarks [NAME ...]` runs bench_NAME.py's `main()` for each (all by default)."""
