"""``twqd case init DIR``: write a commented case-file template to fill in.

The template (:data:`inverse.TEMPLATE` in :mod:`inverse._case`) names every key a case
file takes, with units and defaults; ``twqd reconstruct DIR/case.toml`` runs it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from inverse._case import TEMPLATE, TEMPLATE_MARKS

CASE_FILE = "case.toml"
MARKS_FILE = "marks.csv"


def add_parser(subparsers):
    p = subparsers.add_parser(
        "case", help="case files: write a template to fill in",
        description="Case files hold a whole reconstruction case (marks, vehicle, road, "
        "known values and anti-lock brakes, priors, input histories to fit, where the marks "
        "end, output folder); `twqd reconstruct CASE.toml` runs one.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Example:\n  twqd case init my-case && $EDITOR my-case/case.toml && "
        "twqd reconstruct my-case/case.toml\nExit status: 0 written; 2 bad usage or the "
        "folder cannot be written (nothing is overwritten).",
    )  # fmt: skip
    sub = p.add_subparsers(dest="case_command", metavar="ACTION", required=True)
    init = sub.add_parser("init", help="write DIR/case.toml (commented) and an empty DIR/marks.csv",
                          description="Write a commented case-file template DIR/case.toml and "
                          "an empty mark file DIR/marks.csv (header only) to fill in; an "
                          "existing file is not overwritten.")  # fmt: skip
    init.add_argument("dir", metavar="DIR", help="case folder (created if needed)")
    init.add_argument("--force", action="store_true", help="overwrite existing files")
    init.set_defaults(func=run_init)
    return p


def init_case(folder, *, force: bool = False) -> Path:
    """Write the template ``case.toml`` and an empty ``marks.csv`` into ``folder``;
    returns the case file. ``ValueError`` if a file exists (without ``force``) or the
    folder cannot be written."""
    folder = Path(folder)
    files = {folder / CASE_FILE: TEMPLATE, folder / MARKS_FILE: TEMPLATE_MARKS}
    existing = [str(f) for f in files if f.exists()]
    if existing and not force:
        raise ValueError(f"{', '.join(existing)} already exist(s); use --force to overwrite")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for f, text in files.items():
            f.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot write the case folder {folder}: {exc.strerror or exc}") from None
    return folder / CASE_FILE


def run_init(args) -> int:
    path = init_case(args.dir, force=args.force)
    print(f"wrote {path} and {path.parent / MARKS_FILE}: fill in the survey and the case, "
          f"then run: twqd reconstruct {path}", file=sys.stderr)  # fmt: skip
    return 0
