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
    parameters_argument(parser)


def sensors_argument(parser):
    parser.add_argument("--sensors", default=None, metavar="SET",
                        help="measurement model of the plant: ideal or realistic (encoder 0.1 um, "
                             "40 kPa pressure noise; fmu_plant.sensors); default: the scenario's, "
                             "else ideal")


def parameters_argument(parser):
    parser.add_argument("--parameters", type=Path, default=None, metavar="FILE",
                        help="plant parameter values from an .ssv (SSP) or .json file, e.g. "
                             "the result of 'identify plant'; --set wins over it")
    parser.add_argument("--controller-nominal", action="store_true",
                        help="with --parameters: give the controller's model of the plant "
                             "(its nominal values) the same values")


def start_values(args, controller: str | None = None) -> dict:
    """The ``--set`` values with the ``--parameters`` file beneath them (for ``controller``'s
    nominal values too with ``--controller-nominal``)."""
    from orchestrator.experiment.checks import parse_set
    from orchestrator.experiment.parameters import with_parameters

    nominal = controller if getattr(args, "controller_nominal", False) else None
    return with_parameters(parse_set(args.set), getattr(args, "parameters", None), nominal)
