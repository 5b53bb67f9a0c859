"""No module over about 800 lines without a stated reason (issue 12's mechanical target).

A Python file of the repository longer than ``MAX_LINES`` must say at its top why: a paragraph of
its module docstring starting ``Size:``. Split along a seam instead where there is one.
"""

import ast
import os
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]
MAX_LINES = 800
#: Not the project's code: environments, bundled wheels, build and run outputs.
SKIP = {"wheels", "dist", "out", "scratch", "__pycache__", "node_modules"}


def _python_files() -> list[pathlib.Path]:
    out = []
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if d not in SKIP and not d.startswith(".")]
        out += [pathlib.Path(folder) / f for f in files if f.endswith(".py")]
    return sorted(out)


def test_every_long_module_states_why():
    unexplained = []
    for p in _python_files():
        text = p.read_text(encoding="utf-8")
        n = text.count("\n")
        if n <= MAX_LINES:
            continue
        doc = ast.get_docstring(ast.parse(text)) or ""
        if not any(par.startswith("Size:") for par in doc.split("\n\n")):
            unexplained.append(f"{p.relative_to(ROOT)}: {n} lines")
    assert not unexplained, (
        f"modules over {MAX_LINES} lines without a 'Size:' paragraph in their docstring saying why "
        "(or split them along a seam):\n" + "\n".join(unexplained)
    )


def test_the_walk_covers_every_part_of_the_code():
    files = [p.relative_to(ROOT).parts for p in _python_files()]
    assert {"core", "bridge", "operators", "panels", "commands", "bench", "tests", "tools"} <= {f[0] for f in files}
    assert not any(part.startswith(".") for f in files for part in f)  # no environment (.venv*) inside
