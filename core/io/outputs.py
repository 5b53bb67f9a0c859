"""One run's outputs: checked before the work, locked, staged, and put in place all at once.

A command that writes a set of files into ``--out DIR`` (result.json, calibrated.blend, the
report, undistorted photos; plan.json, survey.json, crew sheets; ...) does it through
:class:`RunOutputs`:

1. **Preflight** (:func:`check_output_dir`, :func:`check_export_file`, :func:`check_export_dir`,
   :func:`check_no_overlap`), before any photo is read: every output path is writable, of the right
   kind, within the platform's limits (255 bytes a name, 4096 a path; Windows 260 unless long paths
   are on) and, when a .blend is written, Blender's 1024-byte path limit; and no output is an input
   (paths resolved, symbolic links followed, hard links compared by inode): an output never
   replaces the survey, a photo, the site or the .blend it was made from. All InputError (exit 2).
2. **Lock**: ``DIR/.domino-lock`` is held (``fcntl.flock``; released by the OS even when the
   process is killed) for the whole run. A second run into the same DIR refuses at once, naming
   the first (its pid, command and start time).
3. **Staging**: every file of the run is written into ``DIR/.domino-staging-<run id>/``. An
   interrupted or failed run removes it: DIR keeps the previous complete set.
4. **Commit** (:meth:`RunOutputs.commit`), with Ctrl-C and SIGTERM held back: the previous set
   (the names in the previous ``domino-manifest.json``, or the known output names) is moved aside,
   the new set is moved in, ``domino-manifest.json`` (the files of this run, its id and command)
   last. A run killed during these few renames (SIGKILL, power loss) leaves a journal that the
   next run into DIR completes before it starts, so DIR shows one run's set, never a mix.

Nothing is written outside DIR except the export paths the user named.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError, OutputError
from .limits import BLENDER_PATH_MAX_BYTES, NAME_MAX_BYTES
from .limits import PATH_MAX_BYTES as _POSIX_PATH_MAX

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from ..hints import PathLike

MANIFEST = "domino-manifest.json"
MANIFEST_FORMAT = "domino-manifest/1"
LOCK = ".domino-lock"
STAGING_PREFIX = ".domino-staging-"
OLD_PREFIX = ".domino-old-"
COMMIT_MARK = ".domino-commit.json"

#: Longest path (bytes): POSIX PATH_MAX; Windows' MAX_PATH without long-path support.
PATH_MAX_BYTES = _POSIX_PATH_MAX if os.name != "nt" else 259
#: Room kept for the longest name a run writes below DIR (a staging folder, a survey folder,
#: ``report_files/residuals_<64-char name>_2.png`` ...).
RESERVE_BYTES = 240


# ----------------------------------------------------------------------------- preflight
def _first_existing(p: Path) -> Path:
    q = p
    while not q.exists() and q != q.parent:
        q = q.parent
    return q


def _check_names(p: Path, flag: str) -> None:
    for part in p.parts:
        if len(os.fsencode(part)) > NAME_MAX_BYTES:
            raise InputError(
                f"a folder or file name in it is {len(os.fsencode(part))} bytes long; the limit is "
                f"{NAME_MAX_BYTES}: choose a shorter name",
                field=flag,
            )


def _check_writable_folder(folder: Path, flag: str, shown: str) -> None:
    """``folder`` (or, when it does not exist yet, its first existing ancestor) is a writable folder."""
    base = _first_existing(folder)
    if not base.is_dir():
        raise InputError(f"{shown}: {base} is a file, not a folder: choose another path", field=flag)
    if not os.access(base, os.W_OK | os.X_OK):
        raise InputError(f"{shown}: the folder {base} is not writable: choose another path", field=flag)


def check_output_dir(
    path: PathLike, *, flag: str = "--out", blend: bool = False, reserve_bytes: int = RESERVE_BYTES
) -> Path:
    """Check that ``path`` can be the output folder (it is created later, under the lock).

    Args:
        path: the folder.
        flag: how messages name it.
        blend: a .blend (and photos it references) will be written below it: Blender's path limit.
        reserve_bytes: longest relative path the run writes below it.

    Returns:
        The absolute path.
    Raises:
        InputError: not a folder, not writable, or a path too long (exit 2).
    """
    shown = os.fspath(path)
    if not shown or "\x00" in shown:
        raise InputError("must be a folder path (it is empty or contains a NUL character)", field=flag)
    p = Path(os.path.abspath(shown))
    _check_names(p, flag)  # before any stat: a name over the limit makes it raise
    n = len(os.fsencode(str(p)))
    if n + reserve_bytes > PATH_MAX_BYTES:
        raise InputError(
            f"{shown} is {n} bytes long; with the files written below it paths would pass the system's "
            f"{PATH_MAX_BYTES}-byte limit: choose a shorter folder",
            field=flag,
        )
    if blend and n + reserve_bytes > BLENDER_PATH_MAX_BYTES:
        raise InputError(
            f"{shown} is {n} bytes long; Blender cannot save or reference files whose path is over "
            f"{BLENDER_PATH_MAX_BYTES} bytes: choose a shorter folder (or --no-blend)",
            field=flag,
        )
    if p.exists() and not p.is_dir():
        raise InputError(f"{shown} exists and is not a folder: choose a folder", field=flag)
    _check_writable_folder(p, flag, shown)
    return p


def check_export_file(path: PathLike, *, flag: str) -> Path:
    """Check an export file path (e.g. ``--export-opencv FILE.yaml``): absolute path returned."""
    shown = os.fspath(path)
    if not shown or "\x00" in shown:
        raise InputError("must be a file path (it is empty or contains a NUL character)", field=flag)
    p = Path(os.path.abspath(shown))
    _check_names(p, flag)
    if len(os.fsencode(str(p))) + 40 > PATH_MAX_BYTES:
        raise InputError(f"{shown} is longer than the system's {PATH_MAX_BYTES}-byte path limit", field=flag)
    if p.is_dir():
        raise InputError(f"{shown} is a folder: give a file name", field=flag)
    if p.exists() and not p.is_file():
        raise InputError(f"{shown} exists and is not a regular file: give a file name", field=flag)
    _check_writable_folder(p.parent, flag, shown)
    _try_write(_first_existing(p.parent), flag, shown)
    return p


def check_export_dir(path: PathLike, *, flag: str, files: Sequence[str] = ()) -> Path:
    """Check an export folder (e.g. ``--export-colmap DIR``) and the ``files`` it will get."""
    shown = os.fspath(path)
    if not shown or "\x00" in shown:
        raise InputError("must be a folder path (it is empty or contains a NUL character)", field=flag)
    p = Path(os.path.abspath(shown))
    _check_names(p, flag)
    if len(os.fsencode(str(p))) + 40 > PATH_MAX_BYTES:
        raise InputError(f"{shown} is longer than the system's {PATH_MAX_BYTES}-byte path limit", field=flag)
    if p.exists() and not p.is_dir():
        raise InputError(f"{shown} exists and is not a folder: choose a folder", field=flag)
    for f in files:
        q = p / f
        if q.exists() and not q.is_file():
            raise InputError(f"{q} exists and is not a regular file: move it or choose another folder", field=flag)
    _check_writable_folder(p, flag, shown)
    if p.is_dir():
        _try_write(p, flag, shown)
    return p


def _try_write(folder: Path, flag: str, shown: str) -> None:
    """Create and remove a file in ``folder``: permissions alone do not tell (root, a read-only
    mount, /proc)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".domino-check-", dir=str(folder))
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise InputError(
            f"{shown}: cannot write in {folder} ({exc.strerror}): choose another path", field=flag
        ) from None


def _identity(p: Path):
    try:
        st = os.stat(p)
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


def check_no_overlap(
    inputs: Iterable[tuple[str, str]],
    outputs: Iterable[tuple[str, str, bool]],
) -> None:
    """Refuse (InputError) when an output would replace or remove an input.

    Args:
        inputs: (description, path) of every input file ("survey", "photo of cam03", ...).
        outputs: (description, path, is_folder) of every output; a folder output is replaced
            whole, so an input anywhere inside it is refused too.
    """
    ins = []
    for what, path in inputs:
        p = Path(os.path.realpath(path))
        ins.append((what, path, p, _identity(p)))
    for owhat, opath, is_dir in outputs:
        o = Path(os.path.realpath(opath))
        oid = _identity(o)
        for what, path, p, pid in ins:
            same = p == o or (oid is not None and pid is not None and oid == pid and not is_dir)
            inside = is_dir and (p == o or o in p.parents)
            if same or inside:
                where = "is" if same else "lies inside"
                raise InputError(
                    f"the {what} {path} {where} the output {opath} ({owhat}), which this run would replace: "
                    "choose another output path (inputs are never overwritten)"
                )


# ----------------------------------------------------------------------------- signals
@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) and SIGTERM back for the duration of the block, then raise
    KeyboardInterrupt if one came. Only in the main thread (elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    sigs = [signal.SIGINT] + ([signal.SIGTERM] if hasattr(signal, "SIGTERM") else [])
    old = {}
    for s in sigs:
        try:
            old[s] = signal.signal(s, lambda signum, frame: got.append(signum))
        except (ValueError, OSError):
            pass
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if got:
            raise KeyboardInterrupt


# ----------------------------------------------------------------------------- the run
class RunOutputs:
    """The outputs of one run into ``out_dir`` (module docstring). Use as a context manager::

        with RunOutputs(out, kind="calibrate", command="...", known=CALIBRATE_SET, inputs=...) as ro:
            write everything below ro.staging
            ro.commit()

    Leaving the block without :meth:`commit` (an error, Ctrl-C) discards the staged files.

    Args:
        out_dir: the output folder (checked with :func:`check_output_dir` first).
        kind: the command ("calibrate"): the previous manifest's files are replaced when it was
            written by the same command (another command's files, e.g. the demo's photos, stay).
        command: the command line, for the lock and the manifest.
        known: names this command writes at the top of ``out_dir``: the previous run's files of
            these names are replaced even without a manifest (older versions wrote none).
        inputs: (description, path) of the run's inputs: refused when the commit would replace one.
        flag: how messages name ``out_dir``.
    """

    def __init__(
        self,
        out_dir: PathLike,
        *,
        kind: str,
        command: str,
        known: Sequence[str] = (),
        inputs: Iterable[tuple[str, str]] = (),
        flag: str = "--out",
    ):
        self.out = Path(os.path.abspath(os.fspath(out_dir)))
        self.kind = kind
        self.command = command
        self.known = tuple(known)
        self.inputs = list(inputs)
        self.flag = flag
        self.run_id = time.strftime("%Y%m%dT%H%M%S") + "-" + uuid.uuid4().hex[:8]
        self.staging = self.out / f"{STAGING_PREFIX}{self.run_id}"
        self._lock_fd: int | None = None
        self._committed = False
        self.started = time.time()

    # -- context
    def __enter__(self) -> RunOutputs:
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if not self._committed:
                self.discard()
        finally:
            self._release()
        if exc_type is not None and issubclass(exc_type, OSError) and not isinstance(exc, InputError):
            if exc.filename and str(exc.filename).startswith(str(self.staging)):
                # name the file where it was going, not the staging folder
                exc.filename = str(self.out) + str(exc.filename)[len(str(self.staging)) :]
            raise OutputError(_os_message(exc, self.out)) from None

    # -- open: folder, lock, recovery, staging
    def open(self) -> None:
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the output folder {self.out}: {exc.strerror}", field=self.flag) from None
        self._acquire()
        try:
            with deferred_interrupts():  # finishing a killed run's commit is a commit too: never half of it
                recover(self.out)
            self.staging.mkdir()
        except OSError as exc:
            self._release()
            raise InputError(
                f"cannot write into the output folder {self.out}: {exc.strerror}: choose another folder",
                field=self.flag,
            ) from None

    def _acquire(self) -> None:
        path = self.out / LOCK
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": self.command,
            "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            "run_id": self.run_id,
        }
        for _ in range(5):
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise InputError(
                    f"cannot write into the output folder {self.out}: {exc.strerror}: choose another folder",
                    field=self.flag,
                ) from None
            if not _try_lock(fd):
                other = _read_lock(fd)
                os.close(fd)
                raise InputError(
                    f"{self.out} is in use by another run ({other}): wait for it to finish or choose another "
                    "output folder",
                    field=self.flag,
                )
            # the file may have been unlinked by its previous holder between open and lock
            if _identity(path) != (os.fstat(fd).st_dev, os.fstat(fd).st_ino):
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, json.dumps(info).encode())
            self._lock_fd = fd
            return
        raise InputError(f"cannot take the lock {path}: another run keeps replacing it", field=self.flag)

    def _release(self) -> None:
        if self._lock_fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.out / LOCK)
        with contextlib.suppress(OSError):
            os.close(self._lock_fd)
        self._lock_fd = None

    def discard(self) -> None:
        """Remove the staged files (the previous set stays as it was)."""
        shutil.rmtree(self.staging, ignore_errors=True)

    # -- commit
    def commit(self, *, then: Callable[[], object] | None = None) -> list[str]:
        """Put the staged set in place of the previous one (module docstring, step 4).

        Args:
            then: optional callable run inside the same protected section after the set is in
                place (writing the export files the user named).

        Returns:
            The names of the new set (top level of ``out_dir``).
        """
        new = sorted(n for n in os.listdir(self.staging) if n != COMMIT_MARK)
        previous = _manifest_files(self.out, self.kind)
        displace = sorted((set(previous) | set(self.known) | set(new)) - {MANIFEST})
        self._check_inputs(displace)
        manifest = {
            "format": MANIFEST_FORMAT,
            "run_id": self.run_id,
            "kind": self.kind,
            "command": self.command,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(self.started)),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "files": new,
        }
        from .survey import atomic_write_text

        atomic_write_text(self.staging / MANIFEST, json.dumps(manifest, indent=1) + "\n")
        with deferred_interrupts():  # the journal and the moves it describes: all or nothing for Ctrl-C
            atomic_write_text(self.staging / COMMIT_MARK, json.dumps({"displace": displace, "new": new}) + "\n")
            _roll_forward(self.out, self.staging, displace, new)
            self._committed = True
            if then is not None:
                then()
        return new

    def _check_inputs(self, names: Sequence[str]) -> None:
        outs = []
        for n in names:
            p = self.out / n
            outs.append((n, str(p), p.is_dir() or (self.staging / n).is_dir()))
        check_no_overlap(self.inputs, outs)


def _try_lock(fd: int) -> bool:
    try:
        import fcntl
    except ImportError:  # Windows: msvcrt byte-range lock
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)  # type: ignore[attr-defined]  # Windows only: the stubs know it there
        except OSError:
            return False
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return False
        if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):
            return True  # a file system without locks (some network mounts): the staging still holds
        raise
    return True


def _read_lock(fd: int) -> str:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        info = json.loads(os.read(fd, 4096).decode("utf-8", "replace") or "{}")
    except (OSError, ValueError):
        info = {}
    if not isinstance(info, dict):
        info = {}
    return (
        f"pid {info.get('pid', '?')} on {info.get('host', '?')}, `{info.get('command', '?')}`, started "
        f"{info.get('started', '?')}"
    )


def _manifest_files(out: Path, kind: str) -> list[str]:
    """The files of the previous run in ``out`` when the same command wrote them."""
    try:
        d = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if not isinstance(d, dict) or d.get("kind") != kind or not isinstance(d.get("files"), list):
        return []
    files = d["files"]
    return [f for f in files if _plain_name(f)]


def _plain_name(f) -> bool:
    """A single file or folder name (never a path: a manifest cannot send the commit elsewhere)."""
    return (
        isinstance(f, str) and bool(f) and "/" not in f and "\\" not in f and f not in (".", "..") and "\x00" not in f
    )


def _roll_forward(out: Path, staging: Path, displace: Sequence[str], new: Sequence[str]) -> None:
    """Idempotent: replace each file in one step, move a previous folder aside and the staged one
    in, the manifest last, clean up.

    ``displace``: names of the previous set (and the new one) at the top of ``out``; ``new``: the
    staged names. A name of ``new`` no longer in staging was already moved in (a resumed commit)."""
    old = out / (OLD_PREFIX + staging.name[len(STAGING_PREFIX) :])
    old.mkdir(exist_ok=True)
    new_set = set(new)
    for name in sorted(set(displace) | new_set):
        cur, aside, staged = out / name, old / name, staging / name
        if name in new_set and not os.path.lexists(staged):
            continue  # moved in before the interruption
        if name in new_set and os.path.lexists(cur) and not _real_dir(cur) and not _real_dir(staged):
            os.replace(staged, cur)  # a file: replaced in one step, so a reader never finds it missing
            continue
        if os.path.lexists(cur):
            if os.path.lexists(aside):
                _remove(aside)
            os.rename(cur, aside)
        if name in new_set:
            os.rename(staged, cur)
    if (staging / MANIFEST).exists():
        os.replace(staging / MANIFEST, out / MANIFEST)
    with contextlib.suppress(OSError):
        os.unlink(staging / COMMIT_MARK)
    shutil.rmtree(staging, ignore_errors=True)
    shutil.rmtree(old, ignore_errors=True)


def _real_dir(p: Path) -> bool:
    return p.is_dir() and not p.is_symlink()


def _remove(p: Path) -> None:
    if _real_dir(p):
        shutil.rmtree(p)
    else:
        os.unlink(p)


def recover(out: Path) -> list[str]:
    """Finish or undo what a killed run left in ``out`` (call with the lock held).

    A staging folder with a commit journal is rolled forward (the killed run had finished its
    work); one without is removed; leftover "old" folders are removed. Returns what was done."""
    done: list[str] = []
    try:
        entries = os.listdir(out)
    except OSError:
        return done
    for name in sorted(entries):
        p = out / name
        if name.startswith(STAGING_PREFIX):
            mark = p / COMMIT_MARK
            if mark.is_file():
                try:
                    journal = json.loads(mark.read_text(encoding="utf-8"))
                    displace, new = journal["displace"], journal["new"]
                except (OSError, ValueError, KeyError, TypeError):
                    displace = new = None
                if isinstance(displace, list) and isinstance(new, list):
                    keep = [d for d in displace if _plain_name(d)]
                    _roll_forward(out, p, keep, [n for n in new if _plain_name(n)])
                    done.append(f"completed the interrupted commit of {name}")
                    continue
            shutil.rmtree(p, ignore_errors=True)
            done.append(f"removed {name}")
    for name in sorted(os.listdir(out)):
        if name.startswith(OLD_PREFIX):
            shutil.rmtree(out / name, ignore_errors=True)
    return done


def _os_message(exc: OSError, out: Path) -> str:
    where = exc.filename or out
    reason = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT if hasattr(errno, "EDQUOT") else errno.ENOSPC):
        reason = "the disk is full"
    elif exc.errno == errno.EFBIG:
        reason = "the file size limit was reached"
    return f"cannot write {where}: {reason}; nothing of this run was kept ({out} holds the previous outputs, if any)"


def write_error(exc: OSError, path: PathLike) -> OutputError:
    """An OutputError for a failed write to ``path`` outside a run folder (an export, --json); for a failed
    rename it names the destination."""
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC:
        reason = "the disk is full"
    elif exc.errno == errno.EFBIG:
        reason = "the file size limit was reached"
    return OutputError(f"cannot write {exc.filename2 or exc.filename or path}: {reason}")


def command_line(argv: Sequence[str] | None = None) -> str:
    """The command line for locks and manifests (``domino calibrate s.json --out d``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    return " ".join(["domino", *args])[:300]
