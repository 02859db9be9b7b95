"""``python -m studies.view RUN_DIR [--out FILE.html] [--snapshot]``: write a run's replay page (and its still)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from planner.errors import InputError
from studies.view import snapshot, write_view


def main(argv: Sequence[str] | None = None) -> int:
    """Write the page (and with ``--snapshot`` the still), print their paths; exit 2 on bad input."""
    parser = argparse.ArgumentParser(prog="python -m studies.view",
                                     description="spacebed: a 3-D replay of a run folder, as one HTML file")
    parser.add_argument("run_dir", type=Path, help="run folder (plan.npz, verification.npz, report.json)")
    parser.add_argument("--out", type=Path, default=None, help="the HTML file (default RUN_DIR/view.html)")
    parser.add_argument("--snapshot", action="store_true", help="also write RUN_DIR/figures/snapshot.png")
    args = parser.parse_args(argv)
    try:
        print(write_view(args.run_dir, args.out))
        if args.snapshot:
            print(snapshot(args.run_dir))
    except InputError as error:
        print(f"spacebed view: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
