"""Studies on top of the master: the control-performance report (``agc-cosim report``), the
parameter sweeps on Dask (``agc-cosim sweep``) and the mill report (``agc-cosim mill-report``).

They use the mill, the archives, the experiment layer, the build and the master; only the
command line (:mod:`orchestrator.cli`, which registers their subcommands) imports them.
"""
