"""Registration cycles, class naming, the documented operator names (docs/blender.md), properties and the CLI
handler."""

import re

# isort: off
import bpy  # bpy first: it puts addon_utils on the path
import addon_utils
# isort: on

from conftest import MODULE  # tests/blender/conftest.py


def test_enable_disable_twice(addon):
    for _ in range(2):
        addon_utils.disable(MODULE, default_set=True)
        assert not hasattr(bpy.types.Scene, "domino")
        assert not hasattr(bpy.types, "DOMINO_PT_main")
        mod = addon_utils.enable(MODULE, default_set=True, handle_error=None)
        assert mod is not None
        assert hasattr(bpy.types.Scene, "domino")
        assert hasattr(bpy.types, "DOMINO_PT_main")
    assert MODULE in bpy.context.preferences.addons


def test_class_naming(addon):
    from importlib import import_module

    reg = import_module(MODULE + ".registration")
    prefixes = {
        bpy.types.Operator: "DOMINO_OT_",
        bpy.types.Panel: "DOMINO_PT_",
        bpy.types.PropertyGroup: "DOMINO_PG_",
        bpy.types.UIList: "DOMINO_UL_",
    }
    assert reg._all_classes
    for cls in reg._all_classes:
        base = next(b for b in prefixes if issubclass(cls, b))
        assert cls.__name__.startswith(prefixes[base]), cls.__name__
        if base is bpy.types.Operator:
            verb_noun = cls.__name__[len("DOMINO_OT_") :]
            assert cls.bl_idname == f"domino.{verb_noun}", cls.bl_idname
            assert re.fullmatch(r"[a-z]+(_[a-z0-9]+)+", verb_noun), verb_noun
            assert cls.__doc__, f"{cls.__name__} needs a docstring (tooltip)"
        if base is bpy.types.Panel:
            assert cls.bl_space_type == "VIEW_3D" and cls.bl_category == "Domino"
    panel_labels = {c.bl_label for c in reg._all_classes if issubclass(c, bpy.types.Panel)}
    assert {"Site", "Tiles", "Cameras", "Calibrate", "Inspect"} <= panel_labels


def test_scene_and_object_properties(addon):
    scene = bpy.context.scene
    assert abs(scene.domino.tile_length_m - 1.020) < 1e-6
    cam = bpy.data.objects.new("c", bpy.data.cameras.new("c"))
    assert cam.domino.role == "NONE"


def test_cli_handler_exit_codes(addon, capsys):
    assert addon.cli.main(["--help"]) == 0
    assert addon.cli.main([]) == 2
    assert addon.cli.main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    assert "no-such-command" in err and "Traceback" not in err


def test_cli_command_registered(addon):
    from importlib import import_module

    reg = import_module(MODULE + ".registration")
    assert reg._cli_handle is not None
    assert reg._cli_command(["--help"]) == 0


def test_every_operator_is_documented_with_its_button(addon):
    """docs/blender.md lists every registered operator by idname with its button label (the names
    scripts rely on), and lists nothing that is not registered."""
    from importlib import import_module
    from pathlib import Path

    reg = import_module(MODULE + ".registration")
    doc = (Path(__file__).resolve().parents[2] / "docs" / "blender.md").read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| `(domino\.\w+)` \| ([^|]+?) \|", doc, flags=re.M))
    ops = {c.bl_idname: c.bl_label for c in reg._all_classes if issubclass(c, bpy.types.Operator)}
    assert ops
    assert rows == ops
