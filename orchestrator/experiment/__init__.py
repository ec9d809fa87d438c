"""Experiments on the loop: scenario files, their checks, the loop system, metrics and plots.

:mod:`.scenario` reads the scenario files (``orchestrator/data/scenarios``), :mod:`.checks`
validates a run's options and start values against the FMUs before anything runs,
:mod:`.loop` wires the plant and a position controller with their gain and sensor sets,
:mod:`.metrics` scores a run, :mod:`.plots` draws it and :mod:`.direct` runs the same loop on the
plain physics and law functions, without FMI (the reference of the FMU runs). Above the master
and the build; below the archives, the mill, the studies and the command line.
"""
