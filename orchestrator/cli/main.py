"""The ``agc-cosim`` console script: the parser of every subcommand and the entry point.

The subcommands are registered by the modules of this package (:mod:`.registry`): the loop's
(:mod:`.loop`: build, run, compare, scenarios, export-ssp), the coil's (:mod:`.mill`) and the
studies' (:mod:`.studies`: sweep, report). Every error is a
:class:`~orchestrator.master.fmi.CosimError`, printed as ``agc-cosim: error: ...`` (no
traceback) with exit code 2.
"""
from __future__ import annotations

import argparse
import logging
import sys

from orchestrator.cli import loop, mill, studies  # noqa: F401 - they register the subcommands
from orchestrator.cli import identify  # noqa: F401 - agc-cosim identify
from orchestrator.cli.registry import COMMANDS, WARNED
from orchestrator.master.fmi import CosimError

log = logging.getLogger("agc-cosim")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("agc-cosim")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "(not installed)"


def _master_loop() -> str:
    from orchestrator.master import stepping

    try:
        return stepping.describe()
    except CosimError as error:  # a bad AGC_COSIM_MASTER_LOOP: say so, --version still works
        return str(error)


#: libraries whose debug output is noise to a user of -vv: kept at warnings
QUIET_LOGGERS = ("matplotlib", "PIL", "fsspec", "asyncio", "distributed", "tornado", "bokeh")


def configure_logging(verbose: int) -> None:
    """-v: info, -vv: debug for the project (``agc-cosim``, ``orchestrator.*``) and the FMUs
    (``fmu.<instance>``); third-party libraries stay at warnings."""
    level = (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    logging.basicConfig(level=level, format="%(name)s: %(levelname)s: %(message)s")
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(max(level, logging.WARNING))


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="agc-cosim", description="Co-simulation of the pump-controlled AGC cylinder and its "
        "position controllers, the roll stand and its gauge and force control (FMI 2.0 and 3.0 "
        "Co-Simulation FMUs, fmpy master).")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="log more (-v: info, -vv: debug, with every FMU message and call "
                             "of the master, the fmu.<instance> loggers)")
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s {_version()}; master loop: {_master_loop()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for cmd in COMMANDS.values():
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        for configure in cmd.configurers:
            configure(p)
        p.set_defaults(handler=cmd.run)
    return parser


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    configure_logging(args.verbose)
    WARNED.clear()
    try:
        return int(args.handler(args) or 0)
    except CosimError as error:
        # one line per problem, each led by the program's name; an FMU's log tail, which
        # follows its refusal indented, stays as it is
        for line in str(error).splitlines() or [""]:
            print(line if line.startswith(" ") else f"agc-cosim: error: {line}",
                  file=sys.stderr)
        return 2
    except OSError as error:  # a file the user named cannot be written or read
        where = f"{error.filename}: " if getattr(error, "filename", None) else ""
        print(f"agc-cosim: error: {where}{error.strerror or error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("agc-cosim: interrupted", file=sys.stderr)
        return 130

