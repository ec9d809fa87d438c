"""Studies on top of the master: the control-performance report (``agc-cosim report``), the
parameter sweeps on Dask (``agc-cosim sweep``) and the mill report (``agc-cosim mill-report``).

They use the master (:mod:`orchestrator.system`), the scenarios and the metrics; nothing in the
master imports them (the CLI loads them as plugins).
"""
