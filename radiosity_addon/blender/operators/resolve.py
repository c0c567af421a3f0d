"""Operator: light and solve again with the stored form factors (after a material or
light change), then write."""

from __future__ import annotations

import bpy

from .running import JobOperator


class RADIOSITY_OT_resolve(JobOperator, bpy.types.Operator):
    """Reuse the stored form factors: light, solve and write again (after material or light changes)"""

    bl_idname = "radiosity.resolve"
    bl_label = "Re-solve"
    bl_options = {"REGISTER", "UNDO"}
    mode = "resolve"
