"""The ``mavtraj`` command. Subcommands live in their own modules, each with ``add_parser``."""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys
import traceback
from collections.abc import Sequence

from mavtraj.errors import MavtrajError

# Each module defines ``add_parser(subparsers)``; the parser it adds sets ``func(args) -> int``.
_SUBCOMMAND_MODULES = (
    "mavtraj.plan_cli",
    "mavtraj.fly_cli",
    "mavtraj.daemon_cli",
    "mavtraj.replay_cli",
    "mavtraj.mission_cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mavtraj", description=__doc__)
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in _SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that subcommand is not built yet
                continue
            raise
        module.add_parser(sub)
    return parser


EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a killed writer
EXIT_INTERNAL_ERROR = 70  # EX_SOFTWARE (sysexits.h)

_NUMBER_LIST = re.compile(r"^-[0-9.][0-9eE.+-]*(,[-+]?[0-9.][0-9eE.+-]*)*$")


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    """``--from -1.5,0,1`` -> ``--from=-1.5,0,1``: argparse would take the value for a flag."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":  # the end of the options: everything after it is positional, as given
            out.extend(argv[i:])
            break
        if (
            tok.startswith("--")
            and "=" not in tok
            and i + 1 < len(argv)
            and _NUMBER_LIST.match(argv[i + 1])
        ):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(
        level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr
    )
    try:
        rc: int = args.func(args)
    except MavtrajError as exc:
        print(f"mavtraj {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mavtraj {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # `mavtraj plan --json | head`: the reader left. Silence the flush at exit too.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except Exception as exc:  # a bug: one line for the user, the traceback with -vv
        if args.verbose >= 2:
            traceback.print_exc()
        print(
            f"mavtraj {args.command}: internal error ({type(exc).__name__}: {exc}); "
            "run with -vv for the traceback and please report it",
            file=sys.stderr,
        )
        return EXIT_INTERNAL_ERROR
    return rc
