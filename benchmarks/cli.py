"""The ``carnav`` console script: a table of subcommands, each imported only when it runs.

:data:`SUBCOMMANDS` names each subcommand, its one-line help and its module. ``carnav
--help`` imports none of them; ``carnav <sub> …`` imports only ``<sub>``'s module, which
exposes ``add_arguments(parser)`` and ``run(args) -> int`` and keeps its heavy imports
inside the functions that use them.

Errors: bad input (:class:`benchmarks.options.UsageError`) prints one line,
``carnav <sub>: error: …``, and exits with status 2; so does a subcommand that needs an
optional extra which is not installed (:data:`EXTRAS`). ``--debug`` shows the traceback
instead. Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NamedTuple


class Subcommand(NamedTuple):
    """One ``carnav`` subcommand."""

    name: str
    """What follows ``carnav``."""
    help: str
    """Its line in ``carnav --help``."""
    module: str
    """The module with ``add_arguments(parser)`` and ``run(args)``, imported when it runs."""


SUBCOMMANDS: tuple[Subcommand, ...] = (
    Subcommand("rollout", "run a policy on a scenario, summarise the episodes (the main job)",
               "benchmarks.rollout"),
    Subcommand("train", "train a PPO/SAC agent (curriculum on random), save model.zip + .json",
               "benchmarks.train"),
    Subcommand("evaluate", "run the seeded evaluation suite for policies; markdown, CSV, plots",
               "benchmarks.evaluate"),
    Subcommand("hw", "run a policy through the hardware adapter (real devices or --emulate)",
               "benchmarks.hw_cmd"),
    Subcommand("detection", "reproduce the paper's obstacle-detection figures (Figs. 6-7, 10)",
               "benchmarks.detection"),
    Subcommand("bench", "print every speed figure: throughput, latency, start-up",
               "benchmarks.bench"),
)  # fmt: skip
"""The subcommands, in ``--help`` order."""

EXTRAS: dict[str, str] = {
    "torch": "rl",
    "stable_baselines3": "rl",
    "ray": "ray",
    "serial": "hw",
    "pynmea2": "hw",
    "nidaqmx": "hw",
    "irsim": "peers",
    "skfmm": "planning-peers",
    "ompl": "planning-peers",
    "rsplan": "planning-peers",
}
"""Top-level module → the optional extra of ``pyproject.toml`` that installs it."""


def missing_package(exc: ModuleNotFoundError) -> str:
    """The top-level package of the module ``exc`` misses."""
    return (exc.name or "").split(".")[0]


def missing_extra(exc: ModuleNotFoundError) -> str | None:
    """The extra that would install the module ``exc`` misses, or ``None`` (not ours: a bug)."""
    return EXTRAS.get(missing_package(exc))


def command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (its first positional word), if it is a known one."""
    for word in argv:
        if word == "--":
            break
        if not word.startswith("-"):
            return word if word in {c.name for c in SUBCOMMANDS} else None
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``carnav`` parser; only ``command``'s module is imported and given its options."""
    parser = argparse.ArgumentParser(
        prog="carnav",
        description="carnav: car-like robot navigation (env, reference planner, RL, hardware).",
        epilog="`carnav COMMAND --help` describes a command's options.",
    )
    debug_help = "show the Python traceback of an error instead of one line"
    parser.add_argument("--debug", action="store_true", help=debug_help)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for c in SUBCOMMANDS:
        if c.name != command:
            sub.add_parser(c.name, help=c.help)
            continue
        module = importlib.import_module(c.module)
        p = sub.add_parser(
            c.name,
            help=c.help,
            description=(module.__doc__ or "").replace("``", ""),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
        module.add_arguments(p)
        p.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``carnav`` console script; returns the exit status."""
    from benchmarks.options import UsageError

    argv = list(sys.argv[1:] if argv is None else argv)
    command = command_of(argv)
    prog = f"carnav {command}" if command else "carnav"
    debug = "--debug" in argv
    try:
        args = build_parser(command).parse_args(argv)
        return int(args.run(args) or 0)
    except UsageError as exc:
        if debug:
            raise
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        extra = missing_extra(exc)
        if extra is None or debug:
            raise
        plain = str(exc).startswith(("No module named", "import of"))
        why = f"{missing_package(exc)} is missing" if plain else str(exc)
        print(
            f"{prog}: error: {why}: install the '{extra}' extra: pip install -e \".[{extra}]\"",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
