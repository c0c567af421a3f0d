"""Operator: bake radiosity into colour attributes (the sidebar's Bake button)."""

from __future__ import annotations

import json
import sys

import bpy

from ...core.solvers import Cancelled
from ..bake import BakeError, bake
from ..scene_read import bakeable_objects


def _print_progress():
    """Progress lines on stderr for background runs: each phase, then every 25%."""
    last = {"phase": None, "quarter": -1}

    def progress(phase, fraction):
        quarter = int(4 * fraction)
        if phase != last["phase"] or quarter > last["quarter"]:
            print(f"radiosity: {phase} {100 * fraction:.0f}%", file=sys.stderr, flush=True)
            last.update(phase=phase, quarter=quarter)

    return progress


class RADIOSITY_OT_bake(bpy.types.Operator):
    """Compute radiosity for the visible meshes and store it as a colour attribute"""

    bl_idname = "radiosity.bake"
    bl_label = "Bake Radiosity"
    bl_options = {"REGISTER", "UNDO"}

    selected_only: bpy.props.BoolProperty(name="Selected Only", default=False)

    def execute(self, context):
        settings = context.scene.radiosity
        objects = bakeable_objects(context, self.selected_only)
        try:
            report = bake(context, objects, settings,
                          _print_progress() if bpy.app.background else None)
        except (BakeError, Cancelled, MemoryError) as exc:
            self.report({"ERROR"}, str(exc) or "bake cancelled")
            return {"CANCELLED"}
        settings.last_report = json.dumps(report)
        level = {"INFO"} if report["converged"] else {"WARNING"}
        self.report(level, f"Radiosity: {report['patches']} patches, {report['message']}, "
                           f"{report['seconds']['total']:.2f} s")
        for note in report["notes"]:
            self.report({"WARNING"}, note)
        return {"FINISHED"}
