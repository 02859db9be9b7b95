"""Trials on the rig: a log format, simulated trials, identification of the rig, refinement.

- :mod:`.log` (with :mod:`.columns`): the trial log, a CSV of 1 ms rows, read with checks.
- :mod:`.simulated` (with :mod:`.rig_truth`): ``spacebed trial``, a run's motor schedule
  replayed on a rig that differs from the model, with sensor noise: the hardware's stand-in.
- :mod:`.identify` (with :mod:`.channels`, :mod:`.rig_fit`): ``spacebed identify``, the
  rig's tension servos fitted to trial logs, with standard deviations.
- :mod:`.refine`: ``spacebed refine``, the run re-derived on the identified rig.
- :mod:`.run_source`: a planning run as the trials read it (set-up, plan, motor schedule).
"""
