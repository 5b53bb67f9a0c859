"""Every public function and method in core/ is annotated (issue 12's mechanical target).

A def whose name does not start with ``_`` (and that is not nested in a private function or
class) must annotate every parameter except ``self`` / ``cls`` and its return. Dunder methods
other than ``__init__`` / ``__call__`` are left to Python's protocols.
"""

import ast
import pathlib

CORE = pathlib.Path(__file__).resolve().parents[2] / "core"


def _missing(tree: ast.Module, rel: str) -> list[str]:
    out: list[str] = []

    def visit(node: ast.AST, prefix: str, private: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.", private or child.name.startswith("_"))
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = child.name
                dunder = name.startswith("__") and name.endswith("__")
                public = not private and (not name.startswith("_") or name in ("__init__", "__call__"))
                if public and not (dunder and name not in ("__init__", "__call__")):
                    a = child.args
                    params = [*a.posonlyargs, *a.args, *a.kwonlyargs]
                    if params and params[0].arg in ("self", "cls") and prefix:
                        params = params[1:]
                    params += [p for p in (a.vararg, a.kwarg) if p is not None]
                    bare = [p.arg for p in params if p.annotation is None]
                    if bare:
                        out.append(f"{rel}:{child.lineno} {prefix}{name}: parameters {', '.join(bare)}")
                    if child.returns is None and name != "__init__":
                        out.append(f"{rel}:{child.lineno} {prefix}{name}: return")
                # a function's inner defs are its own business

    visit(tree, "", False)
    return out


def test_every_public_function_in_core_is_annotated():
    missing: list[str] = []
    for path in sorted(CORE.rglob("*.py")):
        rel = path.relative_to(CORE.parent).as_posix()
        missing += _missing(ast.parse(path.read_text(encoding="utf-8"), filename=rel), rel)
    assert not missing, f"{len(missing)} unannotated public signatures in core/ (annotate them):\n" + "\n".join(missing)


def test_the_check_sees_a_bare_parameter_and_a_missing_return():
    tree = ast.parse(
        "def f(a, b: int):\n    pass\nclass K:\n    def m(self, x: int) -> None: ...\n    def _p(self, y): ...\n"
    )
    assert _missing(tree, "x.py") == ["x.py:1 f: parameters a", "x.py:1 f: return"]
