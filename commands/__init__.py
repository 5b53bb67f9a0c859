"""Headless commands (docs/file_format.md). One module per command, each exposing::

    NAME: str                                   # the sub-command, e.g. "find-grid"
    HELP: str                                   # one line for ``--help``
    def add_arguments(parser: argparse.ArgumentParser) -> None
    def run(args: argparse.Namespace) -> int    # 0 ok, 1 job failed; raise DominoError for bad input

``cli.main`` builds the parser from ``COMMAND_MODULES`` and maps DominoError to exit codes.
Command modules import bpy only inside functions, and only when it is importable.
"""

COMMAND_MODULES = ("find_grid", "calibrate", "predict", "plan", "demo")
