"""``python -m domino_grid <command> ...``: see cli.py."""

import os
import sys

try:
    from .cli import main

    code = main(sys.argv[1:])
except KeyboardInterrupt:  # Ctrl-C before cli.main took over (while Python imports the package)
    sys.stderr.write("domino: interrupted\n")
    code = 130
for stream in (sys.stdout, sys.stderr):
    try:
        stream.flush()
    except (OSError, ValueError):
        pass
# End here, without the interpreter's clean-up: the job is done (or was interrupted) and its outputs
# are in place. The clean-up (Blender's own, when bpy was loaded) takes a while, and a Ctrl-C during
# it would kill the process by signal after a complete run. And a Ctrl-C that landed inside an
# extension module's start-up (numpy and Blender run code through PyRun_String as they import)
# leaves CPython's "unhandled KeyboardInterrupt" flag set although cli.main handled it: the
# interpreter would then kill itself with SIGINT at exit instead of returning the exit code.
os._exit(code)
