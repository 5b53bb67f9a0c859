"""Driving the add-on as its buttons do: operators in a 3D View context with undo pushed after them as
the UI pushes it, and a layout that records what a panel draws (every property it draws must exist)."""

import contextlib
import re

import bpy


@contextlib.contextmanager
def view3d():
    """A VIEW_3D area of the window (as the sidebar's buttons run in it)."""
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=win, area=area, region=region):
        yield area


def op(name: str, /, **props):
    """Press the button of ``domino.<name>``: INVOKE_DEFAULT in a 3D View (headless Blender runs execute),
    then an undo step when the operator declares UNDO, as the UI makes one."""
    cls = getattr(bpy.types, f"DOMINO_OT_{name}")
    with view3d():
        result = getattr(bpy.ops.domino, name)("INVOKE_DEFAULT", **props)
        if result == {"FINISHED"} and "UNDO" in getattr(cls, "bl_options", set()):
            bpy.ops.ed.undo_push(message=cls.bl_label)
    return result


def undo() -> None:
    with view3d():
        bpy.ops.ed.undo()


class OpProps:
    """What a panel sets on an operator button (``row.operator(...).scope = "ALL"``)."""

    def __init__(self, log, idname):
        object.__setattr__(self, "_log", log)
        object.__setattr__(self, "_idname", idname)

    def __setattr__(self, key, value):
        mod, name = self._idname.split(".")
        props = getattr(getattr(bpy.ops, mod), name).get_rna_type().properties
        assert key in props, (self._idname, key)
        self._log.append(("op_prop", f"{self._idname}.{key}", value))


class Layout:
    """Records what a panel draws; checks that every property and operator it draws exists."""

    use_property_split = use_property_decorate = False

    def __init__(self, log, context=None):
        self.log = log
        self.context = context

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, name
        self.log.append(("prop", name, kw.get("text")))

    def operator(self, idname, **kw):
        mod, name = idname.split(".")
        assert hasattr(getattr(bpy.types, f"{mod.upper()}_OT_{name}", None), "bl_idname"), idname
        self.log.append(("op", idname, kw.get("text")))
        return OpProps(self.log, idname)

    def label(self, **kw):
        self.log.append(("label", kw.get("text", ""), None))

    def template_list(self, listtype, list_id, data, propname, active_data, active_propname, **_kw):
        """Draw the list as Blender would: filter_items, then draw_item for every shown item."""
        assert propname in data.bl_rna.properties and active_propname in active_data.bl_rna.properties
        cls = getattr(bpy.types, listtype)
        items = getattr(data, propname)
        fake = type("L", (), {"bitflag_filter_item": 1 << 30, "filter_name": "", "layout_type": "DEFAULT"})()
        if hasattr(cls, "filter_items"):
            flags, order = cls.filter_items(fake, self.context, data, propname)
            assert len(flags) == len(items) and sorted(order) == list(range(len(items)))
            shown = [it for it, f in zip(items, flags) if f]
        else:
            shown = list(items)
        self.log.append(("list", listtype, len(shown)))
        for i, it in enumerate(shown):
            cls.draw_item(
                fake, self.context, Layout(self.log, self.context), data, it, 0, active_data, active_propname, i
            )

    def column(self, **kw):
        if kw.get("heading"):
            self.log.append(("heading", kw["heading"], None))
        return self

    row = box = split = column


def draw_panels(context, names=None) -> list:
    """Call ``draw`` of every Domino panel (or of ``names``); returns the log."""
    log = []
    names = names or [c for c in dir(bpy.types) if c.startswith("DOMINO_PT_")]
    for name in names:
        cls = getattr(bpy.types, name)
        cls.draw(type("P", (), {"layout": Layout(log, context)})(), context)
    return log


_SMALL = {"a", "an", "the", "and", "or", "of", "in", "on", "per", "to", "by", "for", "at", "from", "with", "as"}
_UNITS = {"mm", "px", "um", "m", "x"}


def title_case(label: str) -> bool:
    """Blender's label style: every word capitalised except short function words (not the first);
    text in parentheses (units, file endings), units and names with digits (cam00, 640x480) are free."""
    words = re.findall(r"[A-Za-z][A-Za-z0-9'-]*", re.sub(r"\([^)]*\)", "", label))
    for i, w in enumerate(words):
        if (i and w in _SMALL) or w in _UNITS or any(ch.isdigit() for ch in w):
            continue
        if w[0].islower():
            return False
    return True


# ----------------------------------------------------------------------------- a modal job driven by hand
class FakeWindowManager:
    """The window manager calls of a modal job (operators/_support.JobOperator), recorded: no event loop runs
    headless, so a test sends the TIMER and ESC events itself."""

    def __init__(self):
        self.updates = []

    def progress_begin(self, *_a):
        pass

    def progress_update(self, v):
        self.updates.append(v)

    def progress_end(self):
        pass

    def event_timer_add(self, *_a, **_k):
        return object()

    def event_timer_remove(self, _t):
        pass

    def modal_handler_add(self, _op):
        pass


class FakeWorkspace:
    def __init__(self):
        self.texts = []

    def status_text_set(self, t):
        self.texts.append(t)


class ModalContext:
    """bpy.context with a recording window manager and workspace (the status bar's text)."""

    def __init__(self):
        self.window_manager, self.workspace, self.window = FakeWindowManager(), FakeWorkspace(), None

    def __getattr__(self, name):
        return getattr(bpy.context, name)


TIMER = type("Event", (), {"type": "TIMER", "value": "NOTHING"})()
ESC = type("Event", (), {"type": "ESC", "value": "PRESS"})()
