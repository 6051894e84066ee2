"""The ``gpis-grasp`` command line: one subcommand per module, imported only when used.

Each command module defines ``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": (
        "gpis_grasp.demo",
        "the main job: grasp an object (the can by default) in simulation; write a summary, "
        "figures and an HTML replay",
    ),
    "shape-demo": (
        "gpis_grasp.shape_demo",
        "estimate a random 2D shape from touches; write a figure",
    ),
    "grasp-experiment": (
        "gpis_grasp.experiments.grasp_experiment",
        "experiment B: simulated grasps of box, can, ball over placements; "
        "success with Wilson intervals",
    ),
    "kinematic-grasp": (
        "gpis_grasp.experiments.kinematic_grasp",
        "closed-loop kinematic reach-and-grasp rollouts (Algorithm 1); success table and figures",
    ),
    "shape-experiment": (
        "gpis_grasp.experiments.shape",
        "accuracy vs number of observations on random objects (paper Fig. 6), on Dask",
    ),
    "explore": (
        "gpis_grasp.experiments.exploration",
        "touches chosen by the estimate (active, random): similarity against touches per "
        "strategy, the grasp after exploring, an HTML replay",
    ),
    "reconstruct": (
        "gpis_grasp.reconstruct",
        "a watertight mesh with the posterior std per vertex from a point cloud "
        "(PLY, PCD, XYZ, NPY); a PNG preview",
    ),
    "figures": (
        "gpis_grasp.experiments.figures",
        "belief figures (paper Fig. 2, 4, 5), sensor fusion and real-mesh studies",
    ),
}


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: ...)" to an option's help unless the help already says its default, the
    option is a switch (off unless given) or its default is None (the help says what happens)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            "default" in text
            or action.default is None
            or action.default is argparse.SUPPRESS
            or isinstance(action.default, bool)
        ):
            return text
        return super()._get_help_string(action)


def build_parser(commands: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The ``gpis-grasp`` parser with the options of the named subcommands (importing their
    modules); the others are listed without their options."""
    parser = argparse.ArgumentParser(
        prog="gpis-grasp",
        description="Gaussian-process implicit surfaces for shape estimation and grasping.",
        formatter_class=HelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(
            name, help=help_text, description=help_text, formatter_class=HelpFormatter
        )
        if name in commands:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # Only the chosen command's module is imported (and so only its dependencies).
    chosen = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser([chosen] if chosen else [])
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(importlib.import_module(COMMANDS[args.command][0]).run(args) or 0)
    except ValueError as e:  # bad input that argparse could not see (NaN, a malformed file, ...)
        print(f"gpis-grasp {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
