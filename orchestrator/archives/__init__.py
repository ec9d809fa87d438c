"""Archives and third-party hosts: what other FMI tools read and run.

:mod:`.ssp` writes a wired system as an SSP 1.0 archive (start values, connections, the
scenario's events where each host reads them: :mod:`.events`), :mod:`.hosts` runs FMUs and
archives in non-Python hosts (ecos) and in fmpy's SSP runner with the environment they need.
Above the experiment layer; the mill, the studies and the command line use it.
"""
