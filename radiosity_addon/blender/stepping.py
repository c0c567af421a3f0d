"""What the stepped jobs (the bake, the daylight bake, the annual metrics) share.

A modal operator calls a job's ``step`` from Blender's timer; the steps that would
hold up the interface run on a worker thread, which ``step`` polls. Progress reports
come from either thread and raise ``Cancelled`` once the user pressed Esc, which is
how a long NumPy or Embree stage stops between its batches.
"""

from __future__ import annotations

import threading

from ..core.solvers.base import Cancelled

RUNNING, FINISHED = "RUNNING", "FINISHED"


class Stepped:
    """Mixin for a stepped job: a worker thread, cancel and progress.

    The job has ``step(context, threaded)`` (returning ``RUNNING`` or ``FINISHED``)
    and ``report``, and sets ``_say`` (a ``progress(phase, fraction)`` callback) and
    ``cancelled_text`` (the message of its ``Cancelled``).
    """

    _thread = None
    _error = None
    _cancel = False
    cancelled_text = "cancelled"

    def run(self, context):
        """Run every step on this thread; return the report."""
        while self.step(context, threaded=False) != FINISHED:
            pass
        return self.report

    def cancel(self):
        """Ask the job to stop at its next progress report; nothing will be written."""
        self._cancel = True

    def progress(self, phase, fraction):
        """Record progress (any thread); raise ``Cancelled`` once ``cancel`` was called."""
        self.phase, self.fraction = phase, float(fraction)
        self._say(phase, fraction)
        self._stop_if_cancelled()

    def _stop_if_cancelled(self):
        if self._cancel:
            raise Cancelled(self.cancelled_text)

    def _start(self, target, name):
        """Run ``target()`` on a worker thread; its exception reaches ``_busy``."""
        def work():
            try:
                target()  # no bpy on a worker
            except BaseException as exc:  # noqa: BLE001 - handed to the main thread
                self._error = exc

        self._thread = threading.Thread(target=work, daemon=True, name=name)
        self._thread.start()

    def _busy(self):
        """Whether the worker still runs; once it ended, raise what it raised."""
        if self._thread is None:
            return False
        if self._thread.is_alive():
            return True
        self._thread = None
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        return False
