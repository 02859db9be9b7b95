"""The retimer's check of the path's own limits reads a value that is not a number as outside."""

import numpy as np
import pytest

import planner.retime.check as check
from planner.errors import InputError
from planner.limits import Quantity
from planner.pipeline import build_ocp, make_setup
from planner.problem import load_scenario
from planner.retime import JointPath, PathKernel, PathModel, check_path
from planner.retime.quantities import PathQuantity, along_path


def test_a_path_whose_gimbal_height_is_not_a_number_is_refused(monkeypatch):
    setup = make_setup(load_scenario("two-link-point-to-point"))
    plan = build_ocp(setup).solve()
    model = PathModel(setup, JointPath.from_plan(plan, setup.robot), PathKernel(setup))
    check_path(model)                                     # the path itself is within every limit

    def with_nan(quantity: Quantity) -> PathQuantity:
        entry = along_path(quantity)
        if quantity is not Quantity.GIMBAL_HEIGHT:
            return entry

        def values(*args):
            result = np.array(entry.values(*args), dtype=float)
            result[len(result) // 2, 0] = np.nan
            return result
        return PathQuantity(values)
    monkeypatch.setattr(check, "along_path", with_nan)
    with pytest.raises(InputError, match=r"the path leaves gimbal_below_suspension .* \(nan m\)"):
        check_path(model)
