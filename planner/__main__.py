"""``python -m planner`` runs the ``spacebed`` command."""

from planner.cli import run

run()
