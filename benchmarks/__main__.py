"""Run every benchmark, print a table each, write the results as JSON (``make bench``).

``python -m benchmarks [--out runs/bench.json] [--only simulation|planning|retiming] [--quick]``

``--quick``: 2 s simulations and no empty-cache build (a smoke run, not for reporting).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks import planning, retiming, simulation
from benchmarks._common import machine

BENCHMARKS = ("simulation", "planning", "retiming")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/bench.json",
                        help="JSON file to write (default runs/bench.json)")
    parser.add_argument("--only", choices=BENCHMARKS, action="append",
                        help="run only this benchmark (repeatable)")
    parser.add_argument("--quick", action="store_true", help="short smoke run (not for reporting)")
    args = parser.parse_args(argv)
    chosen = args.only or list(BENCHMARKS)
    info = machine()
    print(f"machine: {info['nproc']} CPU(s), {info['cpu_model']}; Python {info['python']}; "
          f"load {info['loadavg_1_5_15']}")
    results: dict[str, Any] = {"machine": info, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                               "quick": args.quick, "benchmarks": {}}
    failed = False
    for name in chosen:
        print(f"\n== {name} ==", flush=True)
        started = time.perf_counter()
        try:
            if name == "simulation":
                result = simulation.run(duration=2.0 if args.quick else 10.0, repeat=1 if args.quick else 3)
                text = simulation.table(result)
            elif name == "planning":
                result = planning.run(fresh=None if args.quick else planning.TARGET_SCENARIO)
                text = planning.table(result)
            else:
                result = retiming.run()
                text = json.dumps(result, indent=2, default=str)
        except Exception as error:   # one broken benchmark must not hide the others
            result, text, failed = {"error": f"{type(error).__name__}: {error}"}, f"ERROR {error}", True
        result["elapsed_s"] = time.perf_counter() - started
        results["benchmarks"][name] = result
        print(text)
        print(f"({name}: {result['elapsed_s']:.1f} s)", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(results, indent=2, default=str) + "\n")
    tmp.replace(out)
    print(f"\nwrote {out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
