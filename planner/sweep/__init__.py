"""Campaigns and Monte-Carlo studies: many plans, verifications and replays, run on Dask.

``spacebed sweep SWEEP.toml --out DIR [--workers N] [--scheduler ADDRESS] [--resume]`` calls
:func:`planner.sweep.run.run_sweep`.  The sweep file::

    description = "Torque scale against duration."   # required, one line
    scenario = "dual-arm-reach"    # required: a built-in scenario, or a TOML file relative to this one
    task = "plan+verify"           # "plan" | "plan+verify" (default) | "verify" (replays on drawn rigs)
    seed = 7                       # integer >= 0; required with [random] or [rig_truth]
    count = 1                      # draws per case, >= 1; above 1 only with [random] or [rig_truth]
    time_limit_s = 600             # per task, s, in (0, 86400]
    set = ["knots=20"]             # scenario overrides every task gets

    [grid]                         # every combination of these (a full grid)
    "limits.torque_scale" = [0.5, 0.75, 1.0]
    duration = [2.0, 4.0]

    [list]                         # zipped: case i takes value i of every key (one length)
    "goal.left.position" = [[1.6, 0.42, 0.9], [1.6, 0.45, 0.95]]

    [random]                       # per draw, uniform in [low, high], entrywise for a list;
    "weights.effort" = { low = 0.5, high = 2.0 }            # integers for integer ends, and
    duration = { low = 2.0, high = 4.0, step = 0.01 }       # step rounds to its multiples

    [rig_truth]                    # the rig the motor schedule is replayed on, per draw
    declared = true                # the scenario's [rig.uncertainty] ranges (a range below replaces one)
    pulley_friction_N = { relative = 0.3 }        # x(1 + u), u in [-0.3, 0.3]
    sensor_bias_N = { absolute = [-0.1, 0.2] }    # + u, N

Keys of ``[grid]``, ``[list]`` and ``[random]`` are scenario keys as ``--set`` takes them
(quoted where dotted), each set in one place only.  Keys of ``[rig_truth]`` are rig
parameters (:data:`planner.sweep.truth.TRUTH_KEYS`): the tension servos' spelled as
``spacebed trial --rig KEY=VALUE`` spells them (``pulley_friction_N``, ``sensor_bias_N``, ...),
and ``suspension_servo_bandwidth_hz``, ``suspension_servo_damping_ratio``; each is moved from
the scenario's value, on every wire from the wire's own (``[rig.per_wire]``).  The tasks are the
cases (grid × list) times ``count`` draws (:mod:`planner.sweep.tasks`); ``plan`` solves,
``plan+verify`` also certifies by simulation (and with ``[rig_truth]`` replays the certified
plan's motor schedule on the drawn rig), ``verify`` plans each case once and replays it on
every draw.
Modules: :mod:`~planner.sweep.spec` (the file), :mod:`~planner.sweep.truth` (drawn rigs),
:mod:`~planner.sweep.tasks`, :mod:`~planner.sweep.work` (the task functions),
:mod:`~planner.sweep.sandbox` (a process per worker thread: time limits, crashes),
:mod:`~planner.sweep.jobs` (what a Dask worker runs), :mod:`~planner.sweep.backend` (Dask),
:mod:`~planner.sweep.results` (``results.csv``, ``summary.json``), :mod:`~planner.sweep.progress`,
:mod:`~planner.sweep.run`.  This package imports nothing of the planner at its top, so a Dask
worker that unpickles a job loads only :mod:`~planner.sweep.jobs` and the sandbox.
"""
