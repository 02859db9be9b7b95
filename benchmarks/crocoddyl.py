"""Side by side with Crocoddyl, accuracy-matched: the shared script ``../shared/bench/crocoddyl_side_by_side.py``.

``python -m benchmarks.crocoddyl [--croc-venv DIR] [--repeats 5] [--knots 20,100] [--out runs/crocoddyl.json]``

1. Makes the Crocoddyl venv if it is missing (``pip install pin==4.0.0 crocoddyl==3.2.1``; its
   wheels break against our pin 4.1, so never in ours): ``$CROC_VENV`` or ``runs/crocoddyl-venv``.
2. Chooses our grid for ``dual-arm-reach`` (:func:`planner.knots.auto_knots`).
3. Runs the shared script (``$SPACEBED_SIDE_BY_SIDE``, else ``../shared/bench/`` beside the
   checkout) in ``--accuracy`` mode: every Crocoddyl FDDP configuration of its grid solved,
   its torques replayed open loop in a 1 ms RK4 simulation, the tools timed alternately in one
   run (medians of ``--repeats``), our plans at the chosen grid, ``--knots`` and the scenario's.
4. Prints the script's table and the ratios the issue asks for (ours / theirs, ≤ 1 meets it):
   our cheapest certified plan against Crocoddyl's cheapest configuration whose replay ends
   within 1 mm and within 0.1 mm; equal knots against FDDP with RK4.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import venv
from pathlib import Path
from typing import Any

from benchmarks._common import REPO, machine

SCENARIO = "dual-arm-reach"
CROCODDYL_PACKAGES = ("pin==4.0.0", "crocoddyl==3.2.1")


def script_path() -> Path:
    """The shared side-by-side script."""
    configured = os.environ.get("SPACEBED_SIDE_BY_SIDE")
    return Path(configured) if configured else REPO.parent / "shared" / "bench" / "crocoddyl_side_by_side.py"


def crocoddyl_venv(folder: Path) -> Path:
    """``folder`` as a venv holding :data:`CROCODDYL_PACKAGES`, made if missing; its folder."""
    python = folder / "bin" / "python"
    probe = [str(python), "-c", "import crocoddyl, pinocchio"]
    if python.exists() and subprocess.run(probe, capture_output=True, check=False).returncode == 0:
        return folder
    print(f"benchmarks.crocoddyl: making {folder} ({' '.join(CROCODDYL_PACKAGES)}) ...", file=sys.stderr, flush=True)
    venv.create(folder, with_pip=True, clear=True)
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", *CROCODDYL_PACKAGES], check=True)
    return folder


def chosen_knots() -> int:
    """Our grid for :data:`SCENARIO` (``knots = "auto"``)."""
    from planner.knots import auto_knots
    from planner.pipeline import make_setup
    from planner.problem import load_scenario

    return auto_knots(make_setup(load_scenario(SCENARIO))).knots


def ratios(result: dict[str, Any]) -> dict[str, Any]:
    """The issue's ratios from the script's accuracy result (ours / Crocoddyl's, median solve times)."""
    out: dict[str, Any] = {}
    for threshold in result["thresholds_m"]:
        matched = result["accuracy_matched_both_cheapest"].get(f"reach_{threshold:g}_robust")
        out[f"cheapest_within_{threshold:g}_m"] = matched
    for name, row in result["equal_knots"].items():
        if "RK4" in name:
            out[f"equal_knots {name}"] = row
    return out


def run(croc_venv: Path, repeats: int, knots: str, out: Path) -> dict[str, Any]:
    """Run the shared script; the result with the ratios."""
    script = script_path()
    if not script.is_file():
        raise FileNotFoundError(f"no side-by-side script at {script} (set SPACEBED_SIDE_BY_SIDE)")
    folder = crocoddyl_venv(croc_venv)
    ours = chosen_knots()
    out.parent.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, str(script), "--accuracy", "--checkout", str(REPO),
               "--spacebed-venv", str(Path(sys.executable).parent.parent), "--croc-venv", str(folder),
               "--knots", knots, "--spacebed-accuracy-knots", f"{ours},5,10", "--repeats", str(repeats),
               "--out", str(out), "--table", str(out.with_suffix(".md")), "--no-cli-check"]
    done = subprocess.run(command, cwd=REPO, text=True, capture_output=True, check=False)
    if done.returncode not in (0, 1) or not out.exists():
        raise RuntimeError(f"side-by-side failed (exit {done.returncode}): {done.stderr.strip()[-2000:]}")
    result = json.loads(out.read_text())
    summary = [line for line in done.stdout.splitlines() if line.startswith(SCENARIO) or line.startswith("equal")]
    return {"machine": machine(), "our_knots": ours, "ratios": ratios(result), "summary": summary,
            "table": out.with_suffix(".md").read_text(), "result_file": str(out)}


def table(result: dict[str, Any]) -> str:
    """The script's table and the issue's ratios, each with its verdict (ratio ≤ 1)."""
    lines = [result["table"], f"our grid (knots = 'auto'): {result['our_knots']}"]
    for name, row in result["ratios"].items():
        if row is None:
            lines.append(f"{name}: no configuration meets it")
            continue
        verdict = "met" if row["ratio"] <= 1.0 else "NOT met"
        pair = (f"spacebed N={row['spacebed_knots']} {row['spacebed_s']:.3f} s vs Crocoddyl {row['variant']} "
                f"N={row['knots']} {row['crocoddyl_s']:.3f} s" if "variant" in row else
                f"spacebed {row['spacebed_s']:.3f} s vs Crocoddyl {row['crocoddyl_s']:.3f} s")
        lines.append(f"{name}: {pair}: ratio {row['ratio']:.2f} ({verdict})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.crocoddyl", description=__doc__.splitlines()[0])
    parser.add_argument("--croc-venv", default=os.environ.get("CROC_VENV", str(REPO / "runs" / "crocoddyl-venv")))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--knots", default="20,100", help="equal-knots comparisons (comma-separated)")
    parser.add_argument("--out", default=str(REPO / "runs" / "crocoddyl.json"))
    args = parser.parse_args(argv)
    result = run(Path(args.croc_venv), args.repeats, args.knots, Path(args.out))
    print(table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
