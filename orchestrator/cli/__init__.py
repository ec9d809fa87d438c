"""The command line, on top of everything: ``agc-cosim`` (:func:`main`).

Nothing in the project imports this package; it imports the studies, the mill, the archives,
the experiment layer and the build below it.
"""
from orchestrator.cli.main import main, make_parser

__all__ = ["main", "make_parser"]
