"""`demo`: not implemented yet (see the issue tracker); exits 2 with a message until it lands."""
from __future__ import annotations

import argparse
import sys

NAME = "demo"
HELP = "demo (not implemented yet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    sys.stderr.write("domino demo: not implemented yet in this version of Domino Grid\n")
    return 2
