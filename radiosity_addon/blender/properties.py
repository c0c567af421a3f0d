"""Bake settings stored on the scene (``scene.radiosity``)."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty

from ..core.solvers import METHODS


def _method_items(self, context):
    return [(name, name.replace("_", " ").title(), f"Solve with {name}") for name in METHODS]


class RadiositySettings(bpy.types.PropertyGroup):
    method: EnumProperty(name="Method", items=_method_items,
                         description="Iterative or direct method used to solve the system")
    tolerance: FloatProperty(name="Tolerance", default=1e-4, min=1e-12, max=1.0,
                             precision=6, description=(
                                 "Stop when max |r_i A_i| falls below this fraction of the "
                                 "largest emitted power"))
    max_iterations: IntProperty(name="Max Iterations", default=500, min=1)
    rays_per_patch: IntProperty(name="Rays per Patch", default=512, min=1, soft_max=8192,
                                description="Rays shot from each patch to estimate form factors")
    seed: IntProperty(name="Seed", default=0, min=0)
    attribute_name: StringProperty(name="Attribute", default="Radiosity",
                                   description="Colour attribute the radiosity is written to")
    domain: EnumProperty(name="Domain", default="POINT", items=[
        ("POINT", "Smooth", "Per vertex: averaged over the faces around it"),
        ("CORNER", "Flat", "Per face corner: one colour per patch"),
    ])
    exposure: FloatProperty(name="Exposure", default=1.0, min=0.0, soft_max=100.0,
                            description="Multiplier of the baked values in the display material")
    last_report: StringProperty(name="Last Report", default="", options={"HIDDEN"},
                                description="JSON report of the last bake")


def register_properties():
    bpy.types.Scene.radiosity = bpy.props.PointerProperty(type=RadiositySettings)


def unregister_properties():
    del bpy.types.Scene.radiosity
