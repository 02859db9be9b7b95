"""``spacebed verify`` vouches for the schedules a rig would run: the run folder's series and rig CSVs
are those its plan gives, or the verification fails naming what differs."""

import shutil

import numpy as np

from planner.cli import main


def test_verify_names_schedules_edited_after_the_run_was_written(two_link_run, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(two_link_run, run)
    assert main(["verify", str(run)]) == 0
    arrays = dict(np.load(run / "plan.npz"))
    arrays["tau_rig"] = np.full_like(arrays["tau_rig"], 100.0)         # beyond every DD limit
    np.savez(run / "plan.npz", **arrays)
    motors = (run / "rig" / "dd_motors.csv").read_text().splitlines()
    motors[2] = ",".join(["0"] + ["99"] * (len(motors[2].split(",")) - 1))
    (run / "rig" / "dd_motors.csv").write_text("\n".join(motors) + "\n")
    capsys.readouterr()
    assert main(["verify", str(run)]) == 1
    out = capsys.readouterr().out
    assert "the folder's schedules are not those its plan gives" in out
    assert "plan.npz 'tau_rig' differs from what the plan gives at" in out and "100 against" in out
    assert "rig/dd_motors.csv is not the schedule the plan gives" in out
