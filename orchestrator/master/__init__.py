"""The master: loads any FMI 2.0 or 3.0 Co-Simulation FMU with fmpy, wires, steps, records.

:mod:`.fmi` is the thin fmpy layer (one :class:`~.fmi.Fmu` per instance, every status checked;
:class:`~.fmi.CosimError` is the one error the project raises), :mod:`.isolation` gives each
FMU its own bundled modules, :mod:`.system` holds the components and connections and runs them
(:class:`~.system.System`), :mod:`.stepping` and ``_stepper.pyx`` are its loop (Python and
compiled), :mod:`.results` the recording. It knows nothing of this project's models: every
other package of the orchestrator sits on it, and it imports none of them.
"""
