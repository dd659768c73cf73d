"""``twqd params``: print (or write) the full parameter tree as a parameter file.

The output lists every value with its SI unit and a one-line description; it is itself a
valid parameter file, so the usual start of a case is::

    twqd params --road wet_asphalt > case.toml      # then edit the vehicle's values
    twqd simulate --params case.toml ...

With ``--params FILE`` it prints the tree that file resolves to (preset, file values and
derived inputs merged), a check of what a command will actually use.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .._paramfile import FORMATS, dumps_params
from ._common import add_model_args, case_from_args, check_input_file, check_output_file


def add_parser(subparsers) -> None:
    """Register the ``params`` subcommand."""
    p = subparsers.add_parser(
        "params",
        help="print the default parameter tree (a valid parameter file)",
        description="Print the full parameter tree with units and a one-line description "
        "of each value. The output is a valid parameter file for --params.",
    )
    add_model_args(p)
    p.add_argument(
        "--format", choices=FORMATS, default=None,
        help="output format (default: from the suffix of --output, else toml)",
    )  # fmt: skip
    p.add_argument("-o", "--output", metavar="FILE", default=None, help="write to FILE")
    p.set_defaults(func=run)


def run(args) -> int:
    """Print or write the tree; returns the exit status."""
    fmt = args.format
    if args.output:
        suffix = Path(args.output).suffix.lower().lstrip(".")
        if suffix not in FORMATS:
            raise ValueError(f"--output must end in .toml or .json, got {args.output!r}")
        if fmt is not None and fmt != suffix:
            raise ValueError(f"--format {fmt} does not match --output {args.output!r}")
        fmt = suffix
        check_output_file(args.output, "--output")
    if args.params:
        check_input_file(args.params, "--params")
    fmt = fmt or "toml"
    params, maneuver = case_from_args(args)
    text = dumps_params(params, fmt, maneuver=maneuver)
    if args.output:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0
