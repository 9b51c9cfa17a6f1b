"""The options several subcommands share, each defined once: ``add_<option>(parser)`` adds it to
a subcommand's argparse parser."""

from __future__ import annotations

from pathlib import Path

from ..files.sandbox import ALLOW_EXTERNAL_FLAG, SIZE_LIMIT_FLAG
from ..results.files import FIGURE_FORMATS
from ..system.builtin import BUILTIN
from ..system.defaults import FMU_DIR
from ..system.fmu_dir import FMU_DIR_HELP
from .run_options import add_run_arguments


def add_fmu_dir_option(parser, help: str = FMU_DIR_HELP) -> None:
    """``--fmu-dir``: the folder of the project's FMUs (default build/fmus)."""
    parser.add_argument("--fmu-dir", type=Path, default=FMU_DIR, help=help)


def add_quiet_option(parser) -> None:
    """``--quiet``, of every command that runs systems."""
    parser.add_argument("--quiet", action="store_true",
                        help="nothing but errors, warnings and the output folder (no progress, "
                             "metrics or notes)")


def add_wait_option(parser) -> None:
    """``--wait-for-lock``, of every command that writes into an output folder."""
    parser.add_argument("--wait-for-lock", action="store_true",
                        help="if another process is writing into the output folder, wait until "
                             "it ends (default: exit 2, naming it)")


def add_figure_format_option(parser) -> None:
    """``--figure-format``, of every command that draws figures (run, compare, sweep, figures,
    reproduce)."""
    parser.add_argument("--figure-format", choices=FIGURE_FORMATS, default=FIGURE_FORMATS[0],
                        help=f"file format of the figures (default {FIGURE_FORMATS[0]}; "
                             "PNG at 200 dpi, PDF and SVG as vector graphics)")


def add_sandbox_options(parser) -> None:
    """``--allow-external-fmus`` and ``--ssp-size-limit`` (docs/troubleshooting.md 'Security'), of every command
    that reads system files (run, container)."""
    parser.add_argument(ALLOW_EXTERNAL_FLAG, action="store_true",
                        help="run FMUs that a system file names outside its folder or archive "
                             "(absolute or '..' sources; refused by default: an FMU is code)")
    parser.add_argument(SIZE_LIMIT_FLAG, type=float, default=None, metavar="MB",
                        help="at most this many MB extracted from an .ssp (default 300)")


def add_run_options(parser, with_system=True) -> None:
    """The options of ``run`` and ``compare`` (``compare`` runs the built-in systems: no
    ``system`` argument)."""
    if with_system:
        parser.add_argument("system", nargs="?", default="paper",
                            help=f"built-in system ({', '.join(BUILTIN)}), an .ssd/.ssp file or "
                                 "a lone .fmu (default: paper)")
    add_run_arguments(parser, "stop_time", "step")
    parser.add_argument("--set", action="append", default=[], metavar="COMPONENT.PARAMETER=VALUE",
                        help="override a parameter (repeatable), e.g. --set actuator.tip_force_effectiveness=0.1")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default results/<system>)")
    add_fmu_dir_option(parser)
    add_quiet_option(parser)
    add_run_arguments(parser, "blocks", "envelope", "overwrite")
    add_wait_option(parser)
    add_figure_format_option(parser)
