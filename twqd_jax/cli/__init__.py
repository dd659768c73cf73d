"""``twqd`` command line: a thin layer over the public API of :mod:`twqd_jax` and
:mod:`inverse` (the only part of ``twqd_jax`` that uses ``inverse``).

One module per subcommand, each exposing ``add_parser(subparsers)`` (which registers the
subcommand and sets ``func``); :mod:`._common` holds the options and conventions they share.

Exit status (kept stable, README "Command line"):

* 0 (:data:`~._common.EXIT_OK`): success;
* 1 (:data:`~._common.EXIT_FAILED`): the computation failed or did not converge (a
  command raises :class:`~._common.ComputationFailed`);
* 2 (:data:`~._common.EXIT_USAGE`): bad usage or input: argparse errors, ``ValueError``
  (a bad value, naming the option), ``OSError`` on a user's path.

Every error is one line ``twqd <command>: error: <message>`` on stderr, never a traceback;
Python warnings raised while a command runs are one line each,
``twqd <command>: warning: <message>`` (:func:`~._common.report_warnings`).
"""

from __future__ import annotations

import argparse
import sys

from . import case, figures, params, reconstruct, simulate, sweep
from ._common import EXIT_FAILED, EXIT_OK, EXIT_USAGE, ComputationFailed, report_warnings

COMMANDS = (simulate, reconstruct, case, sweep, figures, params)
"""The subcommand modules, in the order ``twqd --help`` lists them."""


def version() -> str:
    """The installed version of twqd-jax (package metadata), else ``twqd_jax.__version__``."""
    from .. import __version__

    return __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="twqd",
        description="Tire wear quantity and difference: forward simulation and "
        "reconstruction of pre-crash speed and braking from tire marks.",
        epilog="Exit status: 0 success, 1 the computation failed or did not converge, "
        "2 bad usage or input.",
    )
    parser.add_argument("--version", action="version", version=f"twqd {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def _path_error(exc: OSError) -> str:
    where = f": {exc.filename!r}" if getattr(exc, "filename", None) else ""
    return f"{exc.strerror or exc}{where}"


def main(argv=None) -> int:
    """Entry point of ``twqd``; returns the exit status: 0 ok, 1 the computation failed or
    did not converge, 2 bad usage or input (argparse's own errors exit 2 as well)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) and usage errors (2), as a status
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    name = f"twqd {args.command}"
    try:
        with report_warnings(args.command):
            status = args.func(args)
        return EXIT_OK if status is None else int(status)
    except ValueError as exc:
        print(f"{name}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"{name}: error: {_path_error(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except ComputationFailed as exc:
        print(f"{name}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
