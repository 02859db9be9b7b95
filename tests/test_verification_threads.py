"""The verification's replays side by side (planner.lanes): the same verification in one thread
as in two, and SPACEBED_THREADS checked as input."""

import numpy as np
import pytest

from planner.certification import certify
from planner.cli import main
from planner.lanes import MAX_THREADS, THREADS_ENV, threads
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario


def _verification(monkeypatch, count):
    monkeypatch.setenv(THREADS_ENV, str(count))
    setup = make_setup(load_scenario("dual-arm-reach"))
    ocp = build_ocp(setup)
    return certify(setup, ocp, ocp.solve()).verification


def test_the_verification_in_two_threads_is_the_one_in_one_thread(monkeypatch):
    one, two = _verification(monkeypatch, 1), _verification(monkeypatch, 2)
    assert one.ok and two.ok
    assert one.fidelity == two.fidelity
    assert one.corner_errors == two.corner_errors and len(one.corner_errors) == 8
    assert [(r.name, r.worst, r.where) for r in one.limits] == [(r.name, r.worst, r.where) for r in two.limits]
    np.testing.assert_array_equal(one.q_ground, two.q_ground)
    np.testing.assert_array_equal(one.q_space, two.q_space)


@pytest.mark.parametrize("value", ["0", "two", "-1", str(MAX_THREADS + 1), "1.5"])
def test_a_bad_thread_count_is_bad_input_before_any_work(monkeypatch, tmp_path, capsys, value):
    monkeypatch.setenv(THREADS_ENV, value)
    code = main(["plan", "dual-arm-reach", "--no-plots", "--out", str(tmp_path / "run")])
    error = capsys.readouterr().err
    assert code == 2
    assert THREADS_ENV in error and repr(value) in error and f"1 to {MAX_THREADS}" in error
    assert not (tmp_path / "run").exists()


def test_the_thread_count_defaults_to_two_cpus_at_most(monkeypatch):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert 1 <= threads() <= 2
    monkeypatch.setenv(THREADS_ENV, " 3 ")
    assert threads() == 3
