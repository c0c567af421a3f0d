"""What the job operators share: the modal loop, progress, and storing the report.

In the UI an operator runs its ``BakeJob`` from a timer-driven modal: main-thread
phases run in a timer tick, the heavy ones on a worker thread that the ticks poll, so
the UI stays responsive; Esc cancels. Under ``blender -b`` (and from scripts, which
call ``execute``) the same job runs synchronously, printing progress on stderr.

The job operators are ``UNDO`` but not ``REGISTER``: a finished bake is one undo step,
and Adjust Last Operation (F9) offers nothing, since its redo would run the whole bake
again synchronously, freezing the UI.
"""

from __future__ import annotations

import json
import sys

import bpy
import numpy as np

from ...core.history import max_unshot_power
from ...core.solvers.base import Cancelled
from .. import preview
from ...core.pipeline import thin_history
from ..bake import BakeError, BakeJob
from ..stepping import FINISHED
from ..scene_read import SceneReadError, taking_part

# Seconds between two polls of a running job.
_TICK = 0.1
_ACTIVE = {}  # the job the UI is running: {"job": BakeJob}


def meshes_or_report(operator, context):
    """The meshes taking part per the scene's settings, or None after reporting why not."""
    settings = context.scene.radiosity
    try:
        return taking_part(context, settings.source, settings.collection)
    except SceneReadError as exc:
        operator.report({"ERROR"}, str(exc))
        return None


class OnMeshes:
    """Mixin of an undoable operator on the meshes taking part: ``run(context, settings,
    objects)`` does the work, once ``meshes_or_report`` found them."""

    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        objects = meshes_or_report(self, context)
        if objects is None:
            return {"CANCELLED"}
        return self.run(context, context.scene.radiosity, objects)


def running_job():
    """The ``BakeJob`` running in the UI, or None."""
    return _ACTIVE.get("job")


def status(job):
    """"solve: 63% of the bake, about 2.1 s left": the phase and the whole bake's bar."""
    return f"{job.phase}: {job.tracker.text().replace('%', '% of the bake', 1)}"


class PrintProgress:
    """Progress lines on stderr for background runs: each phase, then every 25% of it,
    with the whole bake's share done and the time left once ``job`` is set."""

    def __init__(self):
        self.job, self._phase, self._quarter = None, None, -1

    def __call__(self, phase, fraction):
        quarter = int(4 * fraction)
        if phase != self._phase or quarter > self._quarter:
            whole = f" ({self.job.tracker.text()})" if self.job is not None else ""
            print(f"radiosity: {phase} {100 * fraction:.0f}%{whole}", file=sys.stderr,
                  flush=True)
            self._phase, self._quarter = phase, quarter


def _json_value(value):
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    if isinstance(value, set):
        return sorted(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def with_target(report, job):
    """``report`` with ``solve_target``, the max |r_i A_i| the solve stopped under
    (the plot's tolerance line), when the job solved."""
    system = getattr(job, "system", None)  # a daylight job solves per frame
    if system is None or "settings" not in report:
        return report
    target = report["settings"]["tolerance"] * max_unshot_power(system.E, system.area)
    return dict(report, solve_target=target)


def store_report(context, report):
    """Keep ``report`` on the scene (JSON, history thinned) and redraw the panel's plot."""
    if report.get("history"):
        report = dict(report, history=thin_history(report["history"]))
    context.scene.radiosity.last_report = json.dumps(report, default=_json_value)
    preview.update_plot(report)


def summary(report):
    """One line for the status bar and the info log."""
    total = report["seconds"]["total"]
    if report["mode"] == "form_factors":
        return (f"Radiosity: form factors of {report['patches']} patches "
                f"({report['form_factors']['source']}), {total:.2f} s")
    if report["mode"] == "compare":
        return f"Radiosity: compared {', '.join(report['compare'])} in {total:.2f} s"
    return (f"Radiosity: {report['patches']} patches, {report['message']}, {total:.2f} s")


def _redraw(context):
    for area in context.screen.areas if context.screen else ():
        if area.type == "VIEW_3D":
            area.tag_redraw()


class JobOperator:
    """Mixin of the operators that run a ``BakeJob`` of kind ``mode``."""

    mode = "bake"
    bl_options = {"UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None and running_job() is None

    def _objects(self, context):
        settings = context.scene.radiosity
        source = "SELECTED" if getattr(self, "selected_only", False) else settings.source
        return taking_part(context, source, settings.collection)

    def _job(self, context, progress=None):
        return BakeJob(self._objects(context), context.scene.radiosity, self.mode, progress)

    def _failed(self, exc):
        self.report({"ERROR"}, str(exc) if not isinstance(exc, Cancelled)
                    else "Radiosity: cancelled, nothing was written")
        return {"CANCELLED"}

    def _finished(self, context, report):
        store_report(context, report)
        level = {"WARNING"} if report.get("converged") is False else {"INFO"}
        self.report(level, summary(report))
        for note in report["notes"]:
            self.report({"WARNING"}, note)
        return {"FINISHED"}

    def execute(self, context):
        progress = PrintProgress() if bpy.app.background else None
        try:
            job = self._job(context, progress)
            if progress is not None:
                progress.job = job
            report = job.run(context)
        except (BakeError, SceneReadError, Cancelled) as exc:
            return self._failed(exc)
        return self._finished(context, with_target(report, job))

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._run = self._job(context)
        except SceneReadError as exc:
            return self._failed(exc)
        wm = context.window_manager
        _ACTIVE["job"] = self._run
        self._timer = wm.event_timer_add(_TICK, window=context.window)
        wm.progress_begin(0.0, 1.0)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _stop(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        _ACTIVE.clear()
        _redraw(context)

    def cancel(self, context):
        """Blender ends the modal (file load, window closed): stop the worker too."""
        self._run.cancel()
        self._stop(context)

    def modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            self._run.cancel()
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        job = self._run
        try:
            state = job.step(context)
        except (BakeError, Cancelled) as exc:
            self._stop(context)
            return self._failed(exc)
        except Exception as exc:  # a bug: still end the modal, or no job could start again
            self._stop(context)
            return self._failed(RuntimeError(f"Radiosity failed: {type(exc).__name__}: {exc}"))
        context.window_manager.progress_update(job.done)
        if context.workspace is not None:
            context.workspace.status_text_set(f"Radiosity: {status(job)}  (Esc to cancel)")
        _redraw(context)
        if state == FINISHED:
            self._stop(context)
            return self._finished(context, with_target(job.report, job))
        return {"RUNNING_MODAL"}
