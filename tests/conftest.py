"""Shared test settings: hypothesis profile sized for a 2-core machine; the run folders the view's
tests read (planned once a session)."""

from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from planner.cli import main as spacebed
from studies.view import write_view

settings.register_profile("spacebed", max_examples=60, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("spacebed")


def _plan(out: Path, scenario: str) -> Path:
    code = spacebed(["plan", scenario, "--out", str(out), "--no-plots"])
    assert code == 0, f"spacebed plan {scenario} exited {code}"
    return out


@pytest.fixture(scope="session")
def two_link_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder of two-link-point-to-point."""
    return _plan(tmp_path_factory.mktemp("view") / "two-link", "two-link-point-to-point")


@pytest.fixture(scope="session")
def dual_arm_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder of dual-arm-reach."""
    return _plan(tmp_path_factory.mktemp("view") / "dual-arm", "dual-arm-reach")


@pytest.fixture(scope="session")
def two_link_page(two_link_run: Path) -> Path:
    return write_view(two_link_run)


@pytest.fixture(scope="session")
def dual_arm_page(dual_arm_run: Path) -> Path:
    return write_view(dual_arm_run)
