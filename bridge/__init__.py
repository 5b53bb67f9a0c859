"""The only non-UI code that touches bpy: core objects <-> Blender data."""
