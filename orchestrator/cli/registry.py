"""The subcommands of ``agc-cosim``: each module of :mod:`orchestrator.cli` registers its own
with the :func:`command` decorator::

    @command("sweep", "run a parameter sweep")
    def sweep(args): ...
    @sweep.configure
    def _(parser): parser.add_argument(...)
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import Callable


@dataclass
class Command:
    name: str
    help: str
    run: Callable[[argparse.Namespace], int | None]
    configurers: list = field(default_factory=list)

    def configure(self, function):
        """Decorator: ``function(parser)`` adds this command's arguments."""
        self.configurers.append(function)
        return function


COMMANDS: dict[str, Command] = {}
#: warnings said once per command (compare runs three controllers)
WARNED: set = set()


def command(name: str, help: str):
    """Decorator registering ``run(args)`` as the subcommand ``name``; returns the Command."""
    def register(run):
        COMMANDS[name] = Command(name, help, run)
        return COMMANDS[name]
    return register


def warn_once(message: str | None) -> None:
    """Print ``agc-cosim: warning: message`` on stderr, once per command."""
    import sys

    if message and message not in WARNED:
        WARNED.add(message)
        print(f"agc-cosim: warning: {message}", file=sys.stderr)
