"""Runs benchmarks: `python -m benchmarks` (all) or `python -m benchmarks mpi lidar` (bench_mpi, ...)."""

from __future__ import annotations

import importlib
import pkgutil
import sys

import benchmarks


def main(argv: list[str]) -> int:
    available = sorted(m.name[len("bench_"):] for m in pkgutil.iter_modules(benchmarks.__path__)
                       if m.name.startswith("bench_"))
    if any(a in ("-h", "--help") for a in argv):
        print("usage: python -m benchmarks [NAME ...]\navailable: " + " ".join(available))
        return 0
    names = argv or available
    unknown = [n for n in names if n not in available]
    if unknown:
        print(f"unknown benchmark(s) {unknown}; available: {available}", file=sys.stderr)
        return 2
    for name in names:
        print(f"\n=== benchmark {name} ===", flush=True)
        importlib.import_module(f"benchmarks.bench_{name}").main()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
