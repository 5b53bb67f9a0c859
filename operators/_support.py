"""What the operators share: the Output Folder rule, long jobs in a worker thread (progress, Esc), reports.

**Output Folder.** Every operator that writes files writes under ``Scene.domino.output_dir``
(default ``//domino_out/``, next to the .blend). A relative folder needs a saved .blend: pressed as a
button in an unsaved file, the operator asks for a folder (a folder browser) and keeps the answer
in the scene; called from a script, it stops with a message saying what to do. Nothing is ever
written into the process's working directory, and every path kept in the scene is absolute or
relative to the .blend (``//``).

**Long jobs.** :class:`JobOperator` runs the core call of an operator (``work``, no bpy in it) in a
worker thread when the operator is invoked from the UI: the window manager's progress cursor and
the status bar follow the core progress callback, the UI stays responsive, and Esc cancels (the
job stops at its next progress call and its result is thrown away; the operator waits for that,
saying "stopping", and reports "nothing was changed" only then: an Esc that comes after the job's
last progress call, when it may be putting its outputs in place, finishes as usual and says so). Executed (scripts, headless
Blender, where no event loop runs) the same three steps run in place:
``prepare`` (main thread: read the scene) -> ``work`` (core) -> ``finish`` (main thread: write the
scene, report). A core ``DominoError`` becomes one ERROR report and CANCELLED; anything else is a
bug and keeps its traceback.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

import bpy
from bpy.props import StringProperty

from ..core.errors import DominoError

DEFAULT_OUTPUT = "//domino_out/"
#: The calibration's own subfolder of the Output Folder (survey.json, result.json, undistorted/).
CALIBRATION_SUBFOLDER = "calibration"


class OutputFolderError(DominoError):
    """The Output Folder cannot be resolved (relative to an unsaved .blend)."""

    exit_code = 2


def output_folder(scene, sub: str | None = None) -> Path:
    """The scene's Output Folder (or its subfolder ``sub``) as an absolute path.

    A folder given without ``//`` and not absolute is taken relative to the .blend too (never the
    working directory).

    Raises:
        OutputFolderError: the folder is relative and the .blend has never been saved.
    """
    raw = (scene.domino.output_dir or DEFAULT_OUTPUT).strip()
    if not raw.startswith("//") and not os.path.isabs(raw):
        raw = "//" + raw
    if raw.startswith("//") and not bpy.data.filepath:
        raise OutputFolderError(
            f"the .blend is not saved, so the Output Folder '{scene.domino.output_dir or DEFAULT_OUTPUT}' has no "
            "place: save the .blend, or set an absolute Output Folder (Calibrate panel)"
        )
    path = Path(bpy.path.abspath(raw)).resolve()
    return path / sub if sub else path


def output_folder_known(scene) -> bool:
    """True when :func:`output_folder` resolves."""
    try:
        output_folder(scene)
    except OutputFolderError:
        return False
    return True


def user_path(raw: str) -> Path:
    """A file path the user typed, absolute: ``//`` and other relative paths are relative to the .blend.

    Raises:
        OutputFolderError: a relative path in an unsaved .blend (never the working directory).
    """
    raw = raw.strip()
    if not raw.startswith("//") and not os.path.isabs(raw):
        raw = "//" + raw
    if raw.startswith("//") and not bpy.data.filepath:
        raise OutputFolderError(
            f"'{raw}' is relative to the .blend, which is not saved: save it or give an absolute path"
        )
    return Path(bpy.path.abspath(raw)).resolve()


def blend_path(path) -> str:
    """``path`` as the scene keeps it: relative to the .blend (``//``) when the .blend is saved and the
    user prefers relative paths, else absolute."""
    path = os.path.abspath(os.fspath(path))
    if bpy.data.filepath and bpy.context.preferences.filepaths.use_relative_paths:
        try:
            return bpy.path.relpath(path)
        except ValueError:  # another drive (Windows)
            return path
    return path


class OutputFolderMixin:
    """An operator that writes into the Output Folder: in an unsaved .blend, the button asks for one.

    The subclass's ``invoke`` calls :meth:`ask_output_folder` first; its ``execute`` calls
    :meth:`take_output_folder`, which stores the folder the user chose and says whether to invoke
    the operator again (now that the folder is known) instead of carrying on.
    """

    directory: StringProperty(
        name="Output Folder",
        subtype="DIR_PATH",
        default="",
        options={"HIDDEN", "SKIP_SAVE"},
        description="The folder chosen for the outputs of an unsaved .blend (kept as the scene's Output Folder)",
    )

    def ask_output_folder(self, context) -> set | None:
        """Open a folder browser when the Output Folder cannot be resolved (returns the invoke result)."""
        if output_folder_known(context.scene):
            return None
        self.directory = ""
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def take_output_folder(self, context) -> bool:
        """Keep the folder chosen in the browser as the Output Folder; True when one was chosen now."""
        if not self.directory:
            return False
        context.scene.domino.output_dir = os.path.abspath(bpy.path.abspath(self.directory))
        self.directory = ""
        return True

    def reinvoke(self) -> set:
        """Invoke this operator again with its own settings (its modal job starts there)."""
        skip = {"rna_type", "directory"}
        kwargs = {
            p.identifier: getattr(self, p.identifier)
            for p in self.properties.bl_rna.properties
            if p.identifier not in skip and not p.is_readonly
        }
        mod, name = self.bl_idname.split(".")
        getattr(getattr(bpy.ops, mod), name)("INVOKE_DEFAULT", **kwargs)
        return {"FINISHED"}


# ----------------------------------------------------------------------------- jobs
class JobCancelled(BaseException):
    """Raised inside a job's progress callback once Esc was pressed (BaseException: never caught as an error)."""


def sub_progress(progress, start: float, end: float):
    """A progress callback mapping a core call's (done, total) into the fraction [start, end] of a job
    (never backwards: a core call made of stages restarts its count at each)."""
    best = [start]

    def cb(done: int, total: int, message: str) -> None:
        frac = start + (end - start) * (min(max(done, 0), max(total, 1)) / max(total, 1))
        best[0] = max(best[0], frac)
        progress(int(round(1000 * best[0])), 1000, message)

    return cb


class Job:
    """One core job: ``fn(progress)`` run in a worker thread (:meth:`start`) or in place (:meth:`run`)."""

    def __init__(self, fn, label: str):
        self.label = label
        self._fn = fn
        self._lock = threading.Lock()
        self._state = (0, 1, "")
        self.cancel_requested = False
        self.finished = False
        self.cancelled = False
        self.value = None
        self.error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._listener = None

    def progress(self, done: int, total: int, message: str) -> None:
        """The core progress callback (any thread); raises :class:`JobCancelled` once cancelled."""
        if self.cancel_requested:
            raise JobCancelled()
        with self._lock:
            self._state = (int(done), max(int(total), 1), str(message))
        if self._listener is not None:
            self._listener(*self._state)

    def state(self) -> tuple[int, int, str]:
        with self._lock:
            return self._state

    def _run(self) -> None:
        try:
            self.value = self._fn(self.progress)
        except JobCancelled:
            self.cancelled = True
        except BaseException as exc:  # handed to the main thread, which reports or re-raises it
            self.error = exc
        finally:
            self.finished = True

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=f"domino: {self.label}", daemon=True)
        self._thread.start()

    def run(self, listener=None) -> None:
        """Run in place; ``listener(done, total, message)`` sees every progress call."""
        self._listener = listener
        self._run()

    def cancel(self) -> None:
        self.cancel_requested = True

    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()


def _status(context, text: str | None) -> None:
    ws = getattr(context, "workspace", None)
    if ws is not None:
        ws.status_text_set(text)


class JobOperator:
    """Mixin for an operator whose core call is long (see the module docstring).

    Subclasses define ``prepare(context)`` (returns the inputs, or a set to return at once),
    ``work(inputs, progress)`` (the core call; never touches bpy) and
    ``finish(context, inputs, value)`` (returns the operator result).
    """

    _jobs: dict = {}  # bl_idname -> the running Job (one per operator at a time)

    @classmethod
    def job_running(cls) -> bool:
        job = JobOperator._jobs.get(cls.bl_idname)
        return job is not None and not job.finished

    def _busy(self) -> set | None:
        job = JobOperator._jobs.get(self.bl_idname)
        if job is not None and job.alive():
            self.report({"ERROR"}, f"{self.bl_label} is still running (or stopping): wait for it to end")
            return {"CANCELLED"}
        return None

    def execute(self, context):
        busy = self._busy()
        if busy:
            return busy
        inputs = self.prepare(context)
        if isinstance(inputs, set):
            return inputs
        job = Job(lambda progress: self.work(inputs, progress), self.bl_label)
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        try:
            job.run(lambda done, total, _m: wm.progress_update(int(1000 * done / max(total, 1))))
        finally:
            wm.progress_end()
        return self._conclude(context, inputs, job)

    def start_job(self, context) -> set:
        """Start the job modally (call from ``invoke`` after :meth:`prepare`'s checks)."""
        busy = self._busy()
        if busy:
            return busy
        inputs = self.prepare(context)
        if isinstance(inputs, set):
            return inputs
        self._job_inputs = inputs
        job = Job(lambda progress: self.work(inputs, progress), self.bl_label)
        JobOperator._jobs[self.bl_idname] = job
        self._job = job
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 1000)
        _status(context, f"{self.bl_label}: starting (Esc cancels)")
        job.start()
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _end_ui(self, context) -> None:
        wm = context.window_manager
        if getattr(self, "_timer", None) is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        _status(context, None)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            # the worker stops at its next progress call: until it has, nobody can say nothing changed
            # (past its last call it may be putting its outputs in place), so wait for it and say what it did
            job.cancel()
            _status(context, f"{self.bl_label}: stopping (Esc pressed)")
            if not job.finished:
                return {"RUNNING_MODAL"}
        elif event.type != "TIMER":
            return {"PASS_THROUGH"}
        if not job.finished:
            if not job.cancel_requested:
                done, total, message = job.state()
                context.window_manager.progress_update(int(1000 * done / max(total, 1)))
                _status(context, f"{self.bl_label}: {100 * done // max(total, 1)}% {message} (Esc cancels)")
            return {"PASS_THROUGH"}
        self._end_ui(context)
        if job.cancel_requested and not job.cancelled and job.error is None:
            self.report(
                {"WARNING"}, f"{self.bl_label}: Esc came after the work was done; its results are kept and shown"
            )
        return self._conclude(context, self._job_inputs, job)

    def _conclude(self, context, inputs, job: Job) -> set:
        if job.cancelled:
            self.report({"WARNING"}, f"{self.bl_label} cancelled: nothing was changed")
            return {"CANCELLED"}
        if isinstance(job.error, DominoError):
            self.report({"ERROR"}, str(job.error))
            return {"CANCELLED"}
        if job.error is not None:
            raise job.error
        return self.finish(context, inputs, job.value)


# ----------------------------------------------------------------------------- reports
def report_lines(op, lines, level: str = "INFO", *, limit: int = 40) -> None:
    """Report each line (the Info editor keeps them), at most ``limit`` (then how many more)."""
    lines = list(lines)
    for line in lines[:limit]:
        op.report({level}, line)
    if len(lines) > limit:
        op.report({level}, f"... and {len(lines) - limit} more")


class OutputFolderJob(OutputFolderMixin, JobOperator):
    """Mixin for a long job that writes into the Output Folder: from the UI it asks for a folder when
    the .blend has none, then runs in a worker thread; from a script it runs in place."""

    def invoke(self, context, event):
        return self.ask_output_folder(context) or self.start_job(context)

    def execute(self, context):
        if self.take_output_folder(context):
            return self.reinvoke()
        return JobOperator.execute(self, context)


def fail(op, exc) -> set:
    """One ERROR report of a DominoError and CANCELLED."""
    op.report({"ERROR"}, str(exc))
    return {"CANCELLED"}
