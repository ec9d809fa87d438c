"""agc-cosim's orchestrator: the master, and everything built on it, in packages by role.

Imports run one way, from the top of this list to the bottom (``tests/test_architecture.py``
holds it, with the contract in ``pyproject.toml``):

* :mod:`orchestrator.cli` -- the ``agc-cosim`` command line; nothing imports it;
* :mod:`orchestrator.studies` and :mod:`orchestrator.identify` (side by side) -- the control
  report, the sweeps and the mill report; commissioning: fitting the plant and the stand to a
  machine's logs;
* :mod:`orchestrator.mill` and :mod:`orchestrator.archives` (side by side) -- the roll stand of
  a coil; SSP archives and third-party hosts;
* :mod:`orchestrator.experiment` -- scenarios, checks, the loop system, metrics, plots;
* :mod:`orchestrator.build` -- the FMU registry and the builders;
* :mod:`orchestrator.master` -- the FMI master for any FMI 2.0/3.0 CS FMU.

The FMUs' own packages (``fmu_common``, ``fmu_plant``, ``fmu_controller``) never import the
orchestrator.
"""
