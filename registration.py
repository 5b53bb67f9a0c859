"""Register / unregister every class, the Scene/Object properties, menus, handlers and the ``domino`` CLI command.

Classes register in dependency order (pointed-to PropertyGroups first, UILists and parent panels
before child panels) and unregister in mirror order; side effects (properties, File menu entries,
the load and save handlers, the CLI command) are added after the classes and removed first. Operator
modules may define ``register()`` / ``unregister()`` hooks (e.g. app handlers): called after the
properties in OPERATOR_MODULES order, and before them in reverse order on unregister.
Registration errors are never swallowed.
"""

from __future__ import annotations

import bpy
from bpy.app.handlers import persistent

from . import cli, properties
from .bridge import blend_paths
from .operators import OPERATOR_MODULES
from .panels import main as panels_main

_all_classes = (*properties.classes, *(c for m in OPERATOR_MODULES for c in m.classes), *panels_main.classes)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(_all_classes)
_cli_handle = None


def _cli_command(argv) -> int:
    return cli.main(list(argv))


@persistent
def _domino_load_post(*_args) -> None:
    """An opened file: calibrated cameras written without the add-on's properties get them (and files from
    before ownership by reference their registry; bridge.result_scene.adopt_file)."""
    from .bridge import result_scene

    result_scene.adopt_file()


def register() -> None:
    global _cli_handle
    _register_classes()
    properties.register_properties()
    for module in OPERATOR_MODULES:  # optional per-module hooks (handlers), after the properties
        hook = getattr(module, "register", None)
        if hook is not None:
            hook()
    panels_main.register_menus()
    if _domino_load_post not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(_domino_load_post)
    blend_paths.register()  # relative paths follow the .blend on Save As
    _cli_handle = bpy.utils.register_cli_command("domino", _cli_command)


def unregister() -> None:
    global _cli_handle
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    for h in list(bpy.app.handlers.load_post):
        if getattr(h, "__name__", "") == _domino_load_post.__name__:
            bpy.app.handlers.load_post.remove(h)
    blend_paths.unregister()
    panels_main.unregister_menus()
    for module in reversed(OPERATOR_MODULES):
        hook = getattr(module, "unregister", None)
        if hook is not None:
            hook()
    properties.unregister_properties()
    _unregister_classes()
