"""`make bench`: run every benchmarks/bench_*.py (or those named on the command line)."""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    names = sorted(p.stem for p in Path(__file__).parent.glob("bench_*.py"))
    ap = argparse.ArgumentParser(prog="make bench", description="Run pairvo's benchmarks.")
    ap.add_argument("only", nargs="*", metavar="NAME", help=f"benchmarks to run (default: all of {names})")
    args = ap.parse_args(argv)
    unknown = sorted(set(args.only) - set(names))
    if unknown:
        ap.error(f"unknown benchmark(s) {unknown}; choose from {names}")
    failed = []
    for name in args.only or names:
        print(f"== {name}", flush=True)
        t0 = time.perf_counter()
        argv0 = sys.argv
        sys.argv = [name]  # a benchmark with options of its own parses sys.argv: give it none
        try:
            importlib.import_module(f"benchmarks.{name}").main()
        except Exception as exc:  # one failing benchmark must not hide the others' results
            print(f"{name} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            failed.append(name)
        finally:
            sys.argv = argv0
        print(f"   {time.perf_counter() - t0:.1f} s", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
