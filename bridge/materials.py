"""Small shared material builders (emission shaders for overlays and reference images)."""

from __future__ import annotations

import bpy


def _node_material(name: str):
    """The material ``name`` (created if missing) with an empty node tree (4.2 needs use_nodes)."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    mat.node_tree.nodes.clear()
    return mat


def emission_image_material(name: str, img, *, interpolation: str = "Linear"):
    """An emission material showing ``img`` unlit (floorplans, coverage rasters)."""
    mat = _node_material(name)
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.interpolation = interpolation
    em = nt.nodes.new("ShaderNodeEmission")
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(tex.outputs["Color"], em.inputs["Color"])
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    return mat


def emission_colour_material(name: str, rgba):
    """An emission material of one colour (also the viewport colour)."""
    mat = _node_material(name)
    mat.diffuse_color = rgba
    nt = mat.node_tree
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = rgba
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    return mat
