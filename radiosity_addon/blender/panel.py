"""The sidebar panel (View3D > Sidebar > Radiosity): quality, buttons, the estimate,
settings, results and the plot; the developer settings in a closed sub-panel."""

from __future__ import annotations

import json
import textwrap

from dataclasses import fields

import bpy

from ..core.presets import PRESETS, matching_preset
from ..core.settings import BakeSettings
from . import display, estimate, preview
from .bake import stored_form_factors
from .operators.running import running_job, status

# Characters per line of wrapped text in the sidebar at its default width.
_WRAP = 42
# The settings the sub-panels draw by name; any other field of BakeSettings (one added
# since) is drawn under the quality presets.
_DRAWN = {"source", "patching", "patch_size", "rays_per_patch", "seed", "reciprocity",
          "memory_budget", "cache_dir", "estimator", "storage", "method", "tolerance",
          "max_iterations", "compare_methods", "attribute_name", "domain", "output",
          "direct_at_vertices", "indirect_at_vertices", "exposure"}
_OTHERS = tuple(f.name for f in fields(BakeSettings) if f.name not in _DRAWN)
# Pixels of one template_icon scale unit at UI scale 1 (Blender's UI_UNIT_X).
_UI_UNIT = 20

_parsed = {"text": None, "report": None}


def last_report(settings):
    """The last bake's report (dict, parsed once per change), or None."""
    text = settings.last_report
    if text != _parsed["text"]:
        _parsed.update(text=text, report=json.loads(text) if text else None)
    return _parsed["report"]


def _wrapped(layout, text, icon="NONE"):
    for i, line in enumerate(textwrap.wrap(text, _WRAP) or [""]):
        layout.label(text=line, icon=icon if i == 0 else "BLANK1" if icon != "NONE" else "NONE")


def _shown(context):
    return any(display.is_shown(ob) for ob in context.scene.objects)


def _plot_width(context):
    """The plot's width for this sidebar, in pixels, and the UI scale."""
    region = getattr(context, "region", None)
    prefs = context.preferences
    # The effective scale (with the display's DPI); 0 without a window (background).
    scale = (prefs.system.ui_scale or prefs.view.ui_scale) if prefs else 1.0
    if region is None or region.type != "UI":
        return preview.DEFAULT_WIDTH, scale
    return preview.wanted_width(region.width, scale), scale


_pending = {"width": None}  # the width the plot is to be drawn at next


def _redraw_plot():
    width, _pending["width"] = _pending["width"], None
    scene = bpy.context.scene
    report = last_report(scene.radiosity) if scene is not None else None
    if report is not None and width is not None:
        preview.update_plot(report, width)
        for window in bpy.context.window_manager.windows:
            for area in window.screen.areas:
                if area.type == "VIEW_3D":
                    area.tag_redraw()
    return None  # once


def _redraw_plot_at(width):
    """Draw the plot again at ``width`` pixels, outside the panel's draw (where data
    cannot change): from a one-shot timer."""
    if _pending["width"] is None:
        bpy.app.timers.register(_redraw_plot, first_interval=0.0)
    _pending["width"] = width


class _Sidebar:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Radiosity"


def _settings_layout(layout, context, names=()):
    """``layout`` with labels beside values and ``names`` drawn, and the settings."""
    layout.use_property_split = True
    settings = context.scene.radiosity
    for name in names:
        layout.prop(settings, name)
    return layout, settings


class RADIOSITY_PT_main(_Sidebar, bpy.types.Panel):
    bl_label = "Radiosity"
    bl_idname = "RADIOSITY_PT_main"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.radiosity
        job = running_job()
        if job is not None:
            layout.progress(text=f"{status(job)} (Esc to cancel)", factor=job.done,
                            type="BAR")
        row = layout.row(align=True)
        current = matching_preset(settings)
        for pid, label, _, _ in PRESETS:
            row.operator("radiosity.quality_preset", text=label,
                         depress=pid == current).preset = pid
        if _OTHERS:
            col = layout.column()
            col.use_property_split = True
            for name in _OTHERS:
                col.prop(settings, name)
        col = layout.column(align=True)
        col.scale_y = 1.4
        col.operator("radiosity.bake", text="Bake", icon="RENDER_STILL")
        col = layout.column(align=True)
        col.operator("radiosity.bake", text="Bake Selected").selected_only = True
        row = col.row(align=True)
        row.operator("radiosity.compute_form_factors", text="Form Factors Only")
        row.operator("radiosity.resolve", text="Re-solve Only")
        row = layout.row(align=True)
        shown = _shown(context)
        row.operator("radiosity.toggle_display", text="Hide Colors" if shown else "Show Colors",
                     icon="HIDE_ON" if shown else "HIDE_OFF", depress=shown)
        row.operator("radiosity.clear", text="Clear", icon="TRASH")
        layout.prop(settings, "exposure", text="Exposure (stops)")
        if job is None:
            est = estimate.panel_text(context, settings)
            if est is not None and est[1] == "ERROR":
                _wrapped(layout.column(align=True), f"Cannot bake: {est[0]}", icon=est[1])
            elif est is not None:
                layout.label(text=f"Estimate: {est[0]}", icon=est[1])
        stored = stored_form_factors()
        if stored is not None:
            layout.label(text=f"Stored form factors: {stored['patches']} patches",
                         icon="CHECKMARK")


class RADIOSITY_PT_objects(_Sidebar, bpy.types.Panel):
    bl_label = "Objects and Patches"
    bl_parent_id = "RADIOSITY_PT_main"

    def draw(self, context):
        layout, settings = _settings_layout(self.layout, context, ("source",))
        if settings.source == "COLLECTION":
            layout.prop(settings, "collection")
        layout.prop(settings, "patching")
        if settings.patching == "SUBDIVIDE":
            layout.prop(settings, "patch_size")
        layout.prop(settings, "error_target")  # adaptive accuracy (docs/refinement.md)
        layout.prop(settings, "time_budget")


class RADIOSITY_PT_form_factors(_Sidebar, bpy.types.Panel):
    bl_label = "Form Factors"
    bl_parent_id = "RADIOSITY_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        _settings_layout(self.layout, context, ("rays_per_patch", "seed", "reciprocity",
                                                "memory_budget", "cache_dir"))


class RADIOSITY_PT_developer(_Sidebar, bpy.types.Panel):
    """Settings for comparing estimators, storages and solvers: the defaults choose."""

    bl_label = "Developer"
    bl_parent_id = "RADIOSITY_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout, settings = _settings_layout(self.layout, context,
                                            ("estimator", "storage", "method"))
        layout.prop(settings, "tolerance_text", text="Tolerance")
        layout.prop(settings, "max_iterations")
        box = layout.box()
        box.label(text="Compare methods (one line each in the plot)")
        box.prop(settings, "compare_methods")
        box.operator("radiosity.compare_methods", icon="GRAPH")


class RADIOSITY_PT_output(_Sidebar, bpy.types.Panel):
    bl_label = "Output"
    bl_parent_id = "RADIOSITY_PT_main"

    def draw(self, context):
        layout, settings = _settings_layout(self.layout, context,
                                            ("attribute_name", "domain", "output"))
        row = layout.row()
        row.active = settings.domain == "POINT"
        row.prop(settings, "direct_at_vertices")
        row = layout.row()
        row.active = settings.domain == "POINT"
        row.enabled = settings.direct_at_vertices
        row.prop(settings, "indirect_at_vertices")


class RADIOSITY_PT_results(_Sidebar, bpy.types.Panel):
    bl_label = "Results"
    bl_parent_id = "RADIOSITY_PT_main"

    def draw(self, context):
        layout = self.layout
        report = last_report(context.scene.radiosity)
        if report is None:
            layout.label(text="Nothing baked yet")
            return
        col = layout.column(align=True)
        ff = report.get("form_factors", {})
        col.label(text=f"Patches: {report['patches']}   Rays: {report['rays']:,}")
        if report.get("density") is not None:
            col.label(text=f"Density: {100 * report['density']:.1f}%   Memory: "
                           f"{(report.get('memory_bytes') or 0) / 2 ** 20:.1f} MB")
        col.label(text=f"Form factors: {ff.get('storage', '?')}, {ff.get('source', '?')}")
        if "method" in report:
            col.label(text=f"Method: {report['method']}")
            _wrapped(col, f"Why: {report.get('method_reason', '')}")
            col.label(text="Converged" if report["converged"] else "Not converged",
                      icon="CHECKMARK" if report["converged"] else "ERROR")
            _wrapped(col, report["message"])
        est = report.get("estimated_error")
        if est and est.get("total") is not None:
            disc = est.get("discretisation")
            pm = est.get("standard_error")
            col.label(text=f"Estimated error: {100 * est['total']:.1f}%"
                           + ("" if pm is None else f" +/- {100 * pm:.1f}%") + "  (noise "
                           f"{100 * est['noise']:.1f}%, patches "
                           + ("not estimated)" if disc is None else f"{100 * disc:.1f}%)"))
        for name, c in report.get("compare", {}).items():
            col.label(text=f"{name}: {'converged' if c['converged'] else 'not converged'}"
                           + (f", {c['seconds']:.3f} s" if "seconds" in c else ""))
        box = layout.box().column(align=True)
        for phase, seconds in report["seconds"].items():
            box.label(text=f"{phase.replace('_', ' ')}: {seconds:.3f} s")
        for note in report.get("notes", []):
            _wrapped(layout.column(align=True), f"! {note}")
        img = preview.plot_image()
        if img is not None and img.preview is not None:
            width, scale = _plot_width(context)
            if img.size[0] != width:
                _redraw_plot_at(width)
            _wrapped(layout, preview.plot_caption(report))
            # One icon unit is _UI_UNIT x scale pixels: this scale shows the image 1:1.
            layout.template_icon(icon_value=img.preview.icon_id,
                                 scale=img.size[0] / (_UI_UNIT * scale))
            layout.operator("radiosity.show_plot", text="Open Plot in Image Editor",
                            icon="IMAGE_DATA")


classes = (RADIOSITY_PT_main, RADIOSITY_PT_objects, RADIOSITY_PT_form_factors,
           RADIOSITY_PT_output, RADIOSITY_PT_results, RADIOSITY_PT_developer)
