"""Commissioning: fit the plant and the roll stand to a machine's logged measurements.

Beside :mod:`orchestrator.studies` in the layers: it builds on the experiment package (scenarios,
the loop system, parameter files) and the master, and nothing but the command line imports it.

* :mod:`.experiments` -- the designed commissioning tests (plant scenarios) and their logs;
* :mod:`.logs` -- logged signals from a CSV, columns mapped by option;
* :mod:`.model` -- the plant FMU's own physics module, simulated on a log;
* :mod:`.problem` -- unknowns, weighted residuals and their structured Jacobian;
* :mod:`.fit` -- least squares, intervals, correlations, verdicts;
* :mod:`.plant` -- the whole plant fit of ``agc-cosim identify plant``;
* :mod:`.stand` -- the mill modulus and the compaction law from calibration points;
* :mod:`.report` -- the Markdown report with its figures; :mod:`.closed_loop` -- the loop on
  the fitted and the nominal plant;
* :mod:`.synthetic` -- a machine made of the co-simulation (a drawn plant, its logs), which the
  tests and the benchmark fit.
"""
