"""The mill around the cylinder: coils, the roll stand as a system of FMUs, its metrics.

:mod:`.coil` holds the coils and the modes of the stand, :mod:`.stand` wires plant, position or
force controller, roll stand and gauge controller for a coil and mode and scores the run,
:mod:`.direct` is the cylinder-stand coupling on the plain functions (no FMI). Above the
experiment layer; the studies and the command line use it.
"""
