"""Run the benchmarks of the planning targets, print a table each, write the results as JSON (``make bench``).

Those of the flexible links and the sweeps run on their own: ``python -m benchmarks.flexible_links``,
``python -m benchmarks.sweep``.

``python -m benchmarks [--out runs/bench.json] [--only simulation|planning|collision|retiming|crocoddyl] [--quick]``

``--quick``: 2 s simulations, no empty-cache run and no Crocoddyl side by side (a smoke run, not
for reporting).  ``crocoddyl`` makes its own venv (``runs/crocoddyl-venv``, or ``$CROC_VENV``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks import collision, crocoddyl, planning, retiming, simulation
from benchmarks._common import REPO, machine

BENCHMARKS = ("simulation", "planning", "collision", "retiming", "crocoddyl")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/bench.json",
                        help="JSON file to write (default runs/bench.json)")
    parser.add_argument("--only", choices=BENCHMARKS, action="append",
                        help="run only this benchmark (repeatable)")
    parser.add_argument("--quick", action="store_true", help="short smoke run (not for reporting)")
    args = parser.parse_args(argv)
    chosen = args.only or [name for name in BENCHMARKS if not (args.quick and name == "crocoddyl")]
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
            elif name == "collision":
                result = collision.run(1 if args.quick else collision.REPEATS)
                text = collision.table(result)
            elif name == "crocoddyl":
                result = crocoddyl.run(Path(os.environ.get("CROC_VENV", str(REPO / "runs" / "crocoddyl-venv"))), 5,
                                       "20,100", REPO / "runs" / "crocoddyl.json")
                text = crocoddyl.table(result)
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
