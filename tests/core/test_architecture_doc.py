"""docs/architecture.md names only files and functions that exist (the maintainer's map stays true).

Every repository path it mentions (``core/...``, ``bridge/...``, ``tests/...``, ``docs/...``) must
exist, and every dotted name (``core.plan.prediction.predict_survey``, ``bridge.cameras.create_camera``)
must name a module and, after it, something that module defines or imports. Modules are read
with ast, not imported, so bridge/ (bpy) is checked without Blender.
"""

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "architecture.md"
TOP = ("core", "bridge", "operators", "panels", "commands", "tests", "tools", "bench", "docs")
PATH_RE = re.compile(r"(?<![\w./])((?:" + "|".join(TOP) + r")/[\w./-]*[\w/])")
DOTTED_RE = re.compile(r"`((?:core|bridge)(?:\.\w+)+)`")


def _module_file(parts: list[str]) -> pathlib.Path | None:
    base = ROOT.joinpath(*parts)
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _defined(path: pathlib.Path) -> set[str]:
    names: set[str] = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names |= {t.id for t in targets if isinstance(t, ast.Name)}
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
    return names


def _moved_modules() -> dict[str, str]:
    """core/__init__.py's MOVED_MODULES (old flat name -> new path), read without importing."""
    for node in ast.parse((ROOT / "core" / "__init__.py").read_text(encoding="utf-8")).body:
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "MOVED_MODULES":
            return ast.literal_eval(node.value)
    return {}


def _check_dotted(name: str) -> str | None:
    parts = name.split(".")
    moved = _moved_modules()
    if parts[0] == "core" and len(parts) > 1 and parts[1] in moved:  # an old flat name: its new home
        parts = ["core", *moved[parts[1]].split("."), *parts[2:]]
    for k in range(len(parts), 0, -1):
        mod = _module_file(parts[:k])
        if mod is None:
            continue
        rest = parts[k:]
        if not rest:
            return None
        if rest[0] in _defined(mod) and (len(rest) == 1 or k == len(parts) - 2):
            return None  # a name in the module (or one attribute of it: Class.method)
        if mod.name == "__init__.py" and len(rest) > 0 and k == 1:
            return f"`{name}`: no such module"
        return f"`{name}`: {mod.relative_to(ROOT)} defines no {rest[0]}"
    return f"`{name}`: no such module"


def test_every_path_in_the_architecture_doc_exists():
    text = DOC.read_text(encoding="utf-8")
    missing = sorted({p for p in PATH_RE.findall(text) if not (ROOT / p.rstrip("/")).exists()})
    assert not missing, "docs/architecture.md names paths that do not exist:\n" + "\n".join(missing)


def test_every_dotted_name_in_the_architecture_doc_is_defined():
    text = DOC.read_text(encoding="utf-8")
    problems = [m for m in (_check_dotted(n) for n in sorted(set(DOTTED_RE.findall(text)))) if m]
    assert not problems, "docs/architecture.md names what does not exist:\n" + "\n".join(problems)


def test_the_checks_see_a_wrong_path_and_a_wrong_name():
    assert PATH_RE.findall("see core/geometry/nothing_here.py and docs/x.md.") == [
        "core/geometry/nothing_here.py",
        "docs/x.md",
    ]
    assert _check_dotted("core.geometry.camera_model.TsaiCamera") is None
    assert "defines no" in _check_dotted("core.geometry.camera_model.NoSuchThing")
    assert "no such module" in _check_dotted("core.nothing_here.f")
