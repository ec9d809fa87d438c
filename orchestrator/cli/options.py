"""The command-line options the subcommands share, and their one check before anything runs."""
from __future__ import annotations

from pathlib import Path

from orchestrator.build import DEFAULT_FMUS


def experiment_arguments(parser):
    parser.add_argument("--scenario", required=True, help="scenario name (see 'scenarios')")
    parser.add_argument("--fmus", type=Path, default=None,
                        help=f"folder with the FMUs (default {DEFAULT_FMUS}/, built if missing)")
    parser.add_argument("--step", type=float, default=None, help="communication step, s")
    parser.add_argument("--stop-time", type=float, default=None, help="stop time, s")
    parser.add_argument("--set", action="append", default=[], metavar="INSTANCE.NAME=VALUE",
                        help="start value of one instance, e.g. plant.F_c=3250 (repeatable)")
    parser.add_argument("--gains", default=None, help="gain set of the law module, e.g. paper")
    parser.add_argument("--coupling", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    sensors_argument(parser)


def sensors_argument(parser):
    parser.add_argument("--sensors", default=None, metavar="SET",
                        help="measurement model of the plant: ideal or realistic (encoder 0.1 um, "
                             "40 kPa pressure noise; fmu_plant.sensors); default: the scenario's, "
                             "else ideal")
