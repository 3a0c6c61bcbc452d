"""Run the benchmarks: ``python -m benchmarks [simulator grnn ...]``.

Without names every benchmark runs but the opt-in ones (:data:`OPT_IN`: the 10-minute soak, the
calibration intervals' coverage over 160 drives, the live calibration through the node), which
run only when named: ``python -m benchmarks soak``.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import time

import benchmarks

#: Benchmarks that run only when named (long, or loading the machine for minutes).
OPT_IN = frozenset({"soak", "calibration_coverage", "calibration_live"})


def main(argv: list[str]) -> int:
    """Run the named benchmarks (all when ``argv`` is empty); return the exit status."""
    names = sorted(
        m.name[len("bench_") :]
        for m in pkgutil.iter_modules(benchmarks.__path__)
        if m.name.startswith("bench_")
    )
    wanted = argv or [n for n in names if n not in OPT_IN]
    unknown = [n for n in wanted if n not in names]
    if unknown:
        print(f"unknown benchmark(s) {unknown}; available: {names}", file=sys.stderr)
        return 2
    for name in wanted:
        print(f"== benchmark {name}")
        start = time.perf_counter()
        importlib.import_module(f"benchmarks.bench_{name}").main()
        print(f"   ({time.perf_counter() - start:.1f} s)\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
