"""Relative paths in the add-on's properties follow the .blend when it is saved elsewhere.

Blender's Save As remaps the relative (``//``) paths of the data it knows (images, libraries) so
that they still name the same files from the new folder, but not those of an add-on's string
properties: a scene planned in ``site/plan.blend`` with photos at ``//photos/cam00.png`` and saved
as ``backup/plan.blend`` would look for ``backup/photos/cam00.png`` and lose every photo. The save
handlers here do for the add-on's ``FILE_PATH`` / ``DIR_PATH`` properties (every scene's and
object's ``domino`` settings, their collections too: photo entries) what Blender does for its own:
before the file is written a relative path is rewritten relative to the new folder, naming the
same file; after "Save Copy" (the open file stays where it was) the old values come back. Absolute
paths are left alone; a path that cannot be relative to the new folder (another drive) becomes
absolute. Linked (library) data is not touched.
"""

from __future__ import annotations

import os

import bpy
from bpy.app.handlers import persistent

_PATH_SUBTYPES = {"FILE_PATH", "DIR_PATH"}
#: (the file being saved, [(owner, property, value before)]) between save_pre and save_post
_pending: tuple[str, list] | None = None


def rebase_relative(value: str, old_dir: str, new_dir: str) -> str:
    """``value`` (a Blender path) as seen from ``new_dir``: a ``//`` path relative to ``old_dir`` is made
    relative to ``new_dir`` naming the same file (a trailing separator kept); others unchanged."""
    if not value.startswith("//"):
        return value
    target = os.path.normpath(os.path.join(old_dir, value[2:]))
    try:
        rel = os.path.relpath(target, new_dir)
    except ValueError:  # another drive (Windows): no relative path
        return target + (os.sep if value.endswith(("/", "\\")) else "")
    rel = rel.replace(os.sep, "/")
    if value.endswith(("/", "\\")) and not rel.endswith("/"):
        rel += "/"
    return "//" + ("" if rel == "./" else rel)


def _path_properties(group):
    """(owner, identifier) of every file / folder path property of a PropertyGroup and its collections."""
    for prop in group.bl_rna.properties:
        ident = prop.identifier
        if ident == "rna_type":
            continue
        if prop.type == "STRING" and prop.subtype in _PATH_SUBTYPES:
            yield group, ident
        elif prop.type == "COLLECTION":
            for item in getattr(group, ident):
                if isinstance(item, bpy.types.PropertyGroup):
                    yield from _path_properties(item)
        elif prop.type == "POINTER":
            sub = getattr(group, ident)
            if isinstance(sub, bpy.types.PropertyGroup):
                yield from _path_properties(sub)


def _owned_paths():
    for ids in (bpy.data.scenes, bpy.data.objects):
        for id_ in ids:
            group = getattr(id_, "domino", None)
            if id_.library is None and group is not None:
                yield from _path_properties(group)


def rebase_all(old_dir: str, new_dir: str) -> list:
    """Rewrite every relative path of the add-on's properties from ``old_dir`` to ``new_dir``;
    returns [(owner, identifier, value before)] of those changed."""
    changed = []
    for owner, ident in _owned_paths():
        value = getattr(owner, ident)
        new = rebase_relative(value, old_dir, new_dir)
        if new != value:
            setattr(owner, ident, new)
            changed.append((owner, ident, value))
    return changed


def _blend_dir(path: str) -> str:
    return os.path.dirname(os.path.abspath(bpy.path.abspath(path)))


@persistent
def _save_pre(filepath="", *_args) -> None:
    global _pending
    _pending = None
    old = bpy.data.filepath
    if not old or not filepath or not isinstance(filepath, str):
        return  # a first save: '//' meant no folder yet, nothing to keep pointing at
    old_dir, new_dir = _blend_dir(old), _blend_dir(filepath)
    if os.path.normcase(old_dir) != os.path.normcase(new_dir):
        _pending = (filepath, rebase_all(old_dir, new_dir))


@persistent
def _save_post(filepath="", *_args) -> None:
    global _pending
    pending, _pending = _pending, None
    if pending is None or not pending[1]:
        return
    saved, changed = pending
    if os.path.normcase(os.path.abspath(bpy.data.filepath)) != os.path.normcase(os.path.abspath(saved)):
        for owner, ident, value in changed:  # Save Copy: the open file stays in its folder
            setattr(owner, ident, value)


def register() -> None:
    if _save_pre not in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.append(_save_pre)
    if _save_post not in bpy.app.handlers.save_post:
        bpy.app.handlers.save_post.append(_save_post)


def unregister() -> None:
    for handlers, fn in ((bpy.app.handlers.save_pre, _save_pre), (bpy.app.handlers.save_post, _save_post)):
        for h in list(handlers):
            if getattr(h, "__name__", "") == fn.__name__ and getattr(h, "__module__", "") == fn.__module__:
                handlers.remove(h)
