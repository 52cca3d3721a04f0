"""Files and errors, once for the whole package: the layer below every other module.

* :class:`BadInput`: the base class of every bad-input error (a scenario, a sweep, a command
  line, a run folder that is not one...). The ``satfault`` command reports one as one line and
  exit status 2; anything else is a bug and keeps its traceback.
* :func:`one_line` and :func:`excerpt`: messages on one line, with echoed values cut short.
* :func:`write_atomic` and :func:`write_all_atomic`: files written to a temporary file beside
  them (a fresh name each time) and renamed into place, so a failure leaves no partial output;
  :func:`atomic_folder`: a folder filled under a temporary name and renamed into place.
* :func:`read_log`, :func:`read_summary` and :func:`run_folder`: the reading of a run folder
  (``log.npz``, ``summary.json``, ``scenario.yaml``), with one-line errors.
* :func:`parse_yaml` and :func:`parse_set`: the ``--set FIELD=VALUE`` language.
* :class:`ProgressBar`: a one-line progress bar on stderr.
* :func:`bundled_dir` and :func:`scenario_file`: the scenario files that come with the package
  (the repository's ``diagrams/``, installed as the package ``satfault_drake.scenarios``),
  found through the package, so a scenario can be named by its bundled name.

This module imports nothing of the package.
"""

from __future__ import annotations

import contextlib
import copy
import errno
import functools
import importlib.resources
import json
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any, BinaryIO, ParamSpec, TypeVar

import numpy as np
import yaml

T = TypeVar("T")
P = ParamSpec("P")

RUN_FILES = ("log.npz", "summary.json", "scenario.yaml")
# What a run folder may hold besides: the figures satfault plot and animate put in it by
# default. ``satfault run --force`` replaces a folder of these files only.
RUN_FOLDER_FILES = (
    *RUN_FILES,
    *(f"quick_look.{x}" for x in ("png", "pdf", "svg")),
    "animation.html",
)
# The package the bundled scenario files install as (pyproject.toml maps it onto diagrams/).
SCENARIOS_PACKAGE = "satfault_drake.scenarios"
# Longest value a message echoes, in characters.
EXCERPT_CHARS = 80


class BadInput(ValueError):  # noqa: N818 (the name says what it is, not how it is raised)
    """Bad input (a file, a field, an option): reported as one line, exit status 2."""


class RunFolderError(BadInput):
    """A run folder (or log file) that is missing, incomplete or unreadable."""


# --------------------------------------------------------------------------------------------
# Messages.


def excerpt(value: object, limit: int = EXCERPT_CHARS) -> str:
    """``repr(value)`` on one line, cut to about ``limit`` characters (``...`` in the middle)."""
    text = " ".join(repr(value).split())
    if len(text) <= limit:
        return text
    keep = max(limit - 5, 2)
    return f"{text[: keep - keep // 3]} ... {text[-(keep // 3) :]}"


def one_line(message: object, limit: int | None = None) -> str:
    """The message's text with its white space (newlines too) folded; cut to ``limit`` if given.

    Values a message echoes are cut where they are put in it (:func:`excerpt`), not here: the
    paths and names a message is about stay whole.
    """
    text = " ".join(str(message).split())
    if limit is None or len(text) <= limit:
        return text
    return text[: limit - 4].rstrip() + " ..."


class DrakeAssertionError(RuntimeError):
    """One of Drake's internal checks failed (``Failure at ...: condition '...' failed``).

    pydrake raises these as SystemExit, which ``except Exception`` does not catch and which
    would end the caller's program: the project raises them as this error instead.
    """


def drake_assertion(error: BaseException) -> DrakeAssertionError | None:
    """The error as a :class:`DrakeAssertionError` if it is pydrake's SystemExit of a failed
    internal check, else None."""
    if isinstance(error, SystemExit) and str(error.code).startswith("Failure at "):
        return DrakeAssertionError(one_line(error.code))
    return None


def drake_errors(func: Callable[P, T]) -> Callable[P, T]:
    """Decorates a function so that a failed Drake check in it raises
    :class:`DrakeAssertionError` (a RuntimeError), never SystemExit."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> T:
        try:
            return func(*args, **kwargs)
        except SystemExit as e:
            error = drake_assertion(e)
            if error is None:
                raise
            raise error from None

    return wrapper


def not_allowed(field: str, value: object, allowed: str) -> str:
    """The project's bad-input message: ``FIELD: VALUE is not allowed; WHAT IS``."""
    return f"{field}: {excerpt(value)} is not allowed; {allowed}"


def check_argument(
    function: str,
    name: str,
    value: object,
    ok: bool,
    allowed: str,
    error: type[BadInput] = BadInput,
) -> None:
    """Refuses an argument of a public function unless ``ok``, as ``error`` (one line:
    ``FUNCTION(NAME): VALUE is not allowed; ALLOWED``)."""
    if not ok:
        raise error(not_allowed(f"{function}({name})", value, allowed))


# --------------------------------------------------------------------------------------------
# Output paths: every command's output path goes through :func:`resolve_output` before any
# check or decision, so the path checked is the path written.

# Longest name written inside an output folder (a sweep's kept results-replaced-...csv), in
# bytes: an output folder leaves room for it under the system's limit on a path's length.
INNER_NAME_BYTES = 64
# Longest scenario name kept in a default run folder's name, in bytes (the rest is cut).
SAFE_NAME_BYTES = 64


def _limits(folder: Path) -> tuple[int, int]:
    """The system's longest name and longest path in ``folder``, in bytes (255, 4096 if unknown)."""
    name_max, path_max = 255, 4096
    with contextlib.suppress(OSError, ValueError, AttributeError):
        name_max = os.pathconf(folder, "PC_NAME_MAX")
    with contextlib.suppress(OSError, ValueError, AttributeError):
        path_max = os.pathconf(folder, "PC_PATH_MAX")
    return name_max, path_max


def _control_character(text: str) -> str | None:
    return next((c for c in text if ord(c) < 32 or 127 <= ord(c) < 160), None)


def resolve_output(path: str | Path, option: str = "--out", *, inner: int = 0) -> Path:
    """An output path as the system will find it: absolute, its folders' ``..`` and links resolved.

    The last name is kept as it is (a link there is seen as a link, never followed); a last
    name ``.`` or ``..`` is resolved with the rest. ``..`` after a folder that does not exist
    yet goes back up that folder (``nothere/../x`` is ``x``). Checked, writing nothing: the text
    (no NUL, no control character such as a newline, UTF-8); every folder on the way (a link
    that leads nowhere or into a loop, or a file where a folder must be, is refused); each name
    to be made at most the system's longest name, and the whole path, with room for ``inner``
    more bytes of names inside it, at most its longest path.

    Args:
        path: the path as the user gave it.
        option: the option the messages name (``--out``); empty for the path alone.
        inner: the length of the longest name the output will hold (an output folder's files).

    Returns:
        The resolved absolute path.

    Raises:
        BadInput: one line naming ``option`` and the path as given.
    """
    text = os.fsdecode(path) if isinstance(path, bytes) else os.fspath(path)
    try:
        text.encode("utf-8")
        printable = _control_character(text) is None
    except UnicodeEncodeError:
        printable = False
    shown = one_line(text if printable else excerpt(text, 200), 200)  # escaped when odd
    head = f"{option} {shown}" if option else shown

    def refuse(what: str, allowed: str) -> BadInput:
        return BadInput(f"{head}: {what}; allowed: {allowed}")

    if not text:
        raise refuse("is empty", "a path")
    if "\0" in text:
        raise refuse("holds a NUL byte", "a path of printable characters")
    if (c := _control_character(text)) is not None:
        raise refuse(f"holds the control character {c!r}", "a path of printable characters")
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise refuse("holds bytes that are not UTF-8", "a path of UTF-8 text") from None
    given = Path(text)
    parts = list(given.parts)
    if given.is_absolute():
        current, parts = Path(parts[0]), parts[1:]
    else:
        try:
            current = Path(os.path.realpath(os.getcwd()))
        except FileNotFoundError:
            raise refuse("is relative to a working folder that was deleted", "a path") from None
    last = parts.pop() if parts and parts[-1] not in (".", "..") else None
    base = current  # the deepest folder that exists on the way
    new: list[str] = []  # the names after it, to be made
    for name in parts:
        if name == "..":
            current = current.parent
            if new:
                new.pop()
            else:
                base = current
            continue
        step = current / name
        if new:
            current = step
            new.append(name)
        elif step.is_symlink():
            try:
                current = Path(os.path.realpath(step, strict=True))
            except OSError as e:
                why = "a symlink loop" if e.errno == errno.ELOOP else "a symlink leading nowhere"
                raise refuse(
                    f"{excerpt(str(step))} is {why}", "a path through existing folders"
                ) from None
            if not current.is_dir():
                raise refuse(f"{excerpt(str(step))} is not a folder", "a path under a folder")
            base = current
        elif step.exists():
            if not step.is_dir():
                raise refuse(f"{excerpt(str(step))} is not a folder", "a path under a folder")
            current = base = step
        else:
            current = step
            new.append(name)
    result = current if last is None else current / last
    if last is not None and not new and not os.path.lexists(result):
        new.append(last)
    name_max, path_max = _limits(base)
    for name in new:
        size = len(os.fsencode(name))
        if size > name_max:
            raise refuse(
                f"the name {excerpt(name, 40)} is {size} bytes",
                f"names of at most {name_max} bytes",
            )
    size = len(os.fsencode(str(result))) + (1 + inner if inner else 0)
    if size >= path_max:
        raise refuse(
            f"is {size} bytes long as the system finds it ({excerpt(str(result), 60)})",
            f"a path of fewer than {path_max} bytes in all",
        )
    return result


def check_output_file(
    path: str | Path, force: bool, option: str = "--out", *, suffixes: Sequence[str] = ()
) -> Path:
    """Checks the path of an output file before any work, writing nothing; returns it resolved.

    Refused with one line naming ``option`` and the path as given (:class:`BadInput`): what
    :func:`resolve_output` refuses; a name not ending in one of ``suffixes`` (when given); a
    folder; anything existing there (a file, a link, even one leading nowhere) unless
    ``force``, which replaces the file or the link itself, never a link's target; a place
    that is not a writable folder.
    """
    resolved = resolve_output(path, option)
    shown = one_line(path, 200)
    if suffixes and resolved.suffix.lower() not in suffixes:
        raise BadInput(f"{option} {shown}: expected a file name ending in {' or '.join(suffixes)}")
    if resolved.is_dir() and not resolved.is_symlink():
        raise BadInput(f"{option} {shown}: is a folder, expected a file name")
    if os.path.lexists(resolved) and not force:
        raise BadInput(f"{option} {shown}: already exists; use --force to replace it")
    parent = next(p for p in (resolved.parent, *resolved.parents) if p.exists())
    if not os.access(parent, os.W_OK | os.X_OK):
        raise BadInput(f"{option} {shown}: {one_line(parent, 200)} is not writable")
    return resolved


def safe_name(name: str, default: str = "run") -> str:
    """A name (a scenario's, a sweep's) made one safe folder name.

    Letters, digits and ``._+=-`` are kept, every other run of characters (``/``, ``\\``,
    spaces, control characters...) becomes ``_``; dots and dashes at the start are dropped
    (no ``..``, no hidden name, no name read as an option), dots at the end too; the result is
    cut to :data:`SAFE_NAME_BYTES` bytes. ``default`` when nothing is left.
    """
    text = re.sub(r"[^\w.+=-]+|\.{2,}", "_", name).strip("_").lstrip(".-").rstrip(".")
    raw = text.encode("utf-8", "replace")[:SAFE_NAME_BYTES]
    text = raw.decode("utf-8", "ignore").rstrip(".")
    return text or default


def is_plain_name(name: str) -> bool:
    """Whether ``name`` is one name (no folder, no ``..``, no control character, UTF-8)."""
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return (
        name not in ("", ".", "..")
        and "/" not in name
        and os.sep not in name
        and "\0" not in name
        and _control_character(name) is None
        and len(name.encode("utf-8")) <= 255
    )


# --------------------------------------------------------------------------------------------
# Atomic writes.

Content = bytes | str | Callable[[BinaryIO], Any]


def _file_mode() -> int:
    """The mode an ordinary new file gets (mkstemp makes its files private)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


# The temporary file of a write of ``NAME``: ``.NAME.satfault-XXXXXXXX.tmp`` (a fresh X each
# time), locked with flock while its writer lives. A writer killed before its rename (kill -9,
# power loss) leaves it; the next write into that folder removes it (:func:`clean_temporaries`).
_TMP_MARK = ".satfault-"
_TMP_RE = re.compile(r"\..+\.satfault-[a-z0-9_]{8}\.tmp", re.S)
# Longest part of an output's name its hidden names (temporary files and folders) keep, in
# bytes: a longer name is cut and a hash of it added, so a hidden name never exceeds the
# system's limit on names when the output's own name does not.
_HIDDEN_NAME_BYTES = 100


def _hidden_stem(name: str) -> str:
    """``name`` as its hidden names hold it: itself, or cut with a hash of it when long."""
    raw = os.fsencode(name)
    if len(raw) <= _HIDDEN_NAME_BYTES:
        return name
    import hashlib

    cut = os.fsdecode(raw[: _HIDDEN_NAME_BYTES - 9].decode("utf-8", "ignore").encode("utf-8"))
    return f"{cut}~{hashlib.sha256(raw).hexdigest()[:8]}"


def _write_temporary(path: Path, content: Content) -> tuple[Path, int]:
    """The content written to a fresh temporary file beside ``path``; its path and the open
    descriptor holding its lock (closed by the caller after the rename)."""
    import fcntl

    while True:
        fd, name = tempfile.mkstemp(
            prefix=f".{_hidden_stem(path.name)}{_TMP_MARK}", suffix=".tmp", dir=path.parent
        )
        fcntl.flock(fd, fcntl.LOCK_EX)
        with contextlib.suppress(OSError):
            if os.lstat(name).st_ino == os.fstat(fd).st_ino:
                break
        os.close(fd)  # a cleaner removed it before it was locked: take another
    tmp = Path(name)
    try:
        with os.fdopen(os.dup(fd), "wb") as f:
            if isinstance(content, str):
                f.write(content.encode("utf-8"))
            elif isinstance(content, bytes):
                f.write(content)
            else:
                content(f)
        os.chmod(tmp, _file_mode())
    except BaseException:
        tmp.unlink(missing_ok=True)
        os.close(fd)
        raise
    return tmp, fd


def clean_temporaries(folder: str | Path) -> list[Path]:
    """Removes the temporary files of ours a killed writer left in ``folder``; returns them.

    Only regular files named as ours (``.NAME.satfault-XXXXXXXX.tmp``) whose lock nobody holds
    are removed: never a link, a folder, a file of another name, nor one a live writer is
    filling. Run by every write into the folder (:func:`write_all_atomic`).
    """
    import fcntl

    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    flags = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    for entry in entries:
        if not _TMP_RE.fullmatch(entry.name):
            continue
        with contextlib.suppress(OSError):
            if not entry.is_file(follow_symlinks=False):
                continue
            fd = os.open(entry.path, flags)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # OSError: a live writer's
                if os.lstat(entry.path).st_ino == os.fstat(fd).st_ino:
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
            finally:
                os.close(fd)
    return removed


_RENAME_NOREPLACE = 1


def _rename_noreplace(src: Path, dst: Path) -> None:
    """Renames ``src`` to ``dst`` in one step that fails (FileExistsError) when ``dst`` exists."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            fn = ctypes.CDLL(None, use_errno=True).renameat2
        except (OSError, AttributeError):
            fn = None
        if fn is not None:
            at_fdcwd = -100
            if fn(at_fdcwd, os.fsencode(src), at_fdcwd, os.fsencode(dst), _RENAME_NOREPLACE) == 0:
                return
            err = ctypes.get_errno()
            if err not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
                raise OSError(err, os.strerror(err), str(dst))
    try:
        os.link(src, dst)  # fails when dst exists, whatever it is
    except FileExistsError:
        raise
    except OSError:  # no hard links here: checked, then renamed
        if os.path.lexists(dst):
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst)) from None
        os.rename(src, dst)
        return
    os.unlink(src)


def write_all_atomic(contents: Mapping[Path, Content], *, replace: bool = True) -> list[Path]:
    """Writes every file to a temporary file beside it, then renames them all into place.

    A content is bytes, text (written as UTF-8) or a function writing to a binary file. Each
    path is resolved first (:func:`resolve_output`: ``..`` and links of its folders), missing
    parent folders are made, and the temporary files of ours that a killed writer left in
    those folders are removed (:func:`clean_temporaries`). A failure while writing leaves no
    output file, no temporary file and no folder it made behind. With ``replace`` False an
    existing file (or link) at a path is never replaced: FileExistsError, and none is written.
    Returns the paths, in order, as given.

    Raises:
        BadInput: a path that cannot be an output (see :func:`resolve_output`).
        FileExistsError: ``replace`` False and a path exists.
    """
    tmps: dict[Path, Path] = {}
    locks: list[int] = []
    made_dirs: list[Path] = []
    placed: list[Path] = []
    targets = [resolve_output(p, "") for p in contents]
    try:
        cleaned: set[Path] = set()
        for path, content in zip(targets, contents.values(), strict=True):
            missing = [p for p in (path.parent, *path.parent.parents) if not p.exists()]
            path.parent.mkdir(parents=True, exist_ok=True)
            made_dirs.extend(reversed(missing))
            if path.parent not in cleaned:
                clean_temporaries(path.parent)
                cleaned.add(path.parent)
            tmps[path], fd = _write_temporary(path, content)
            locks.append(fd)
        if not replace:
            for path in tmps:
                if os.path.lexists(path):
                    raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(path))
        for path, tmp in tmps.items():
            if replace:
                os.replace(tmp, path)
            else:
                _rename_noreplace(tmp, path)
                placed.append(path)
    except BaseException:
        for tmp in tmps.values():
            tmp.unlink(missing_ok=True)
        for path in placed:  # new files of this write (replace False): none was there before
            path.unlink(missing_ok=True)
        for d in reversed(made_dirs):
            with contextlib.suppress(OSError):
                d.rmdir()
        raise
    finally:
        for fd in locks:
            os.close(fd)
    return [Path(p) for p in contents]


def write_atomic(path: str | Path, content: Content, *, replace: bool = True) -> Path:
    """Writes one file atomically (see :func:`write_all_atomic`); returns its path."""
    return write_all_atomic({Path(path): content}, replace=replace)[0]


# The hidden folders beside an output folder ``NAME`` while it is written: the new output is
# filled in ``.NAME.satfault-new-XXXXXXXX`` (locked with flock while its writer lives), the
# previous one set aside as ``.NAME.satfault-old-XXXXXXXX`` (the same X) when the two folders
# cannot be exchanged in one step. :func:`recover_folder` finishes or undoes a write that a
# crash (kill -9, power loss) interrupted.
_NEW, _OLD = ".satfault-new-", ".satfault-old-"
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swaps two folders in one step (Linux renameat2 RENAME_EXCHANGE); False when unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _locked(folder: Path) -> bool:
    """Whether a live writer holds the folder's lock."""
    import fcntl

    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


def _ours(folder: Path, kind: str, name: str) -> str | None:
    """The X of a hidden folder ``.NAME<kind>X`` of ours (a real folder, not a link), or None."""
    prefix = f".{_hidden_stem(name)}{kind}"
    tail = folder.name[len(prefix) :]
    if not folder.name.startswith(prefix) or not re.fullmatch(r"[A-Za-z0-9_]{8}", tail):
        return None
    return tail if folder.is_dir() and not folder.is_symlink() else None


def recover_folder(out_dir: str | Path) -> list[str]:
    """Finishes or undoes an interrupted write of ``out_dir``; returns what it did (one line each).

    Run before every write of an output folder (and by the checks before a run), so the next run
    repairs what a crash left: a complete new output whose previous one was set aside (the crash
    came between the two renames) is put in place; a previous output set aside with no new one
    is put back; hidden leftovers of ours nobody holds are removed. Only folders named as ours
    (``.NAME.satfault-new-X``, ``.NAME.satfault-old-X``) are touched, never a link's target.
    """
    out_dir = Path(out_dir)
    parent, name = out_dir.parent, out_dir.name
    done: list[str] = []
    if not parent.is_dir():
        return done
    news: dict[str, Path] = {}
    olds: dict[str, Path] = {}
    for entry in parent.iterdir():
        if (x := _ours(entry, _NEW, name)) is not None:
            news[x] = entry
        elif (x := _ours(entry, _OLD, name)) is not None:
            olds[x] = entry
    for x, old in sorted(olds.items()):
        new = news.pop(x, None)
        if new is not None and _locked(new):
            continue  # its writer is still at work
        if not out_dir.exists() and not out_dir.is_symlink():
            if new is not None:
                os.rename(new, out_dir)
                done.append(f"{out_dir}: the interrupted write's new output put in place")
            else:
                os.rename(old, out_dir)
                done.append(f"{out_dir}: the previous output put back")
                continue
        shutil.rmtree(old, ignore_errors=True)
        done.append(f"{old}: removed (the previous output, already replaced)")
    for new in news.values():
        if not _locked(new):
            shutil.rmtree(new, ignore_errors=True)
            done.append(f"{new}: removed (an unfinished write)")
    return done


@contextlib.contextmanager
def atomic_folder(out_dir: str | Path, *, replace: bool = True) -> Iterator[Path]:
    """A temporary folder beside ``out_dir`` to fill; put in place of ``out_dir`` at the end.

    ``out_dir`` is resolved first (:func:`resolve_output`: ``..`` and the links of its
    folders), so the folder checked is the folder replaced. An existing ``out_dir`` is replaced
    (the caller decides whether it may be: see :func:`check_output_folder`); with ``replace``
    False only a missing or empty one is, in one step, and a folder another writer filled
    meanwhile is left as it is (FileExistsError). On an error the temporary folder is removed
    and ``out_dir`` is left as it was. The replacement is one exchange of the two folders where
    the system has one (Linux), otherwise two renames; a crash at any instant leaves the old
    output or the new one at ``out_dir``, or hidden folders the next write's
    :func:`recover_folder` resolves.
    ``out_dir`` a symlink is refused (a write never follows a link).
    """
    import fcntl

    shown = one_line(out_dir, 200)
    out_dir = resolve_output(out_dir, "")
    if out_dir.is_symlink():
        raise BadInput(f"{shown}: is a symlink; allowed: a real folder (never written through)")
    recover_folder(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{_hidden_stem(out_dir.name)}{_NEW}", dir=out_dir.parent))
    tmp.chmod(_folder_mode())  # mkdtemp makes it private; a run folder is an ordinary one
    lock = os.open(tmp, os.O_RDONLY | os.O_DIRECTORY)
    fcntl.flock(lock, fcntl.LOCK_EX)
    try:
        yield tmp
        if not replace:
            try:  # onto nothing or an empty folder; a folder filled meanwhile is refused
                os.rename(tmp, out_dir)
            except OSError as e:
                if e.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
                    raise FileExistsError(
                        errno.EEXIST, "exists and is not empty (written meanwhile)", shown
                    ) from None
                raise
        elif out_dir.is_dir() and _exchange(tmp, out_dir):
            shutil.rmtree(tmp, ignore_errors=True)  # now the previous output
        elif out_dir.exists():
            old = tmp.with_name(tmp.name.replace(_NEW, _OLD, 1))
            os.rename(out_dir, old)
            os.rename(tmp, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        os.close(lock)


def check_output_folder(
    out_dir: str | Path,
    force: bool,
    *,
    option: str = "--out",
    marker: str = "summary.json",
    allowed: Sequence[str] = RUN_FOLDER_FILES,
    inputs: Sequence[str | Path] = (),
) -> Path:
    """Checks an output folder before any work; writes only :func:`recover_folder`'s repairs.

    The path is resolved first (:func:`resolve_output`, with room for the folder's files):
    every check reads the folder the write will replace. Refused with one line naming
    ``option`` and the user's path (:class:`BadInput`): what :func:`resolve_output` refuses;
    a folder another run is writing into now (it holds the lock of its hidden new folder); a
    symlink;
    something not a folder; a folder that is not empty unless ``force``; with ``force``, a
    folder that is not recognisably a previous output of the same command (it must hold
    ``marker`` and nothing but the files ``allowed``); ``.``, ``/``, the working folder or one of
    its ancestors, and a folder holding one of the ``inputs`` (the scenario file); a parent that
    is not a writable folder. Returns ``out_dir`` resolved: the path to write.
    """
    shown = one_line(out_dir, 200)
    out_dir = resolve_output(out_dir, option, inner=INNER_NAME_BYTES)

    def refuse(what: str, allowed_text: str) -> BadInput:
        return BadInput(f"{option} {shown}: {what}; allowed: {allowed_text}")

    if out_dir.is_symlink():
        raise refuse("is a symlink", "a real folder (a run never writes through a symlink)")
    resolved = out_dir.resolve()
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents or resolved == Path(resolved.anchor):
        raise refuse(
            "is the working folder, one of its ancestors or the root",
            "a folder of its own, e.g. runs/NAME",
        )
    for item in inputs:
        item_path = Path(item).resolve()
        if resolved == item_path or resolved in item_path.parents:
            raise refuse(
                f"holds the input {one_line(item, 200)}",
                "a folder of its own, not one holding the scenario",
            )
    recover_folder(out_dir)
    if _live_writer(out_dir):
        raise refuse(
            "another satfault command is writing into it now",
            "a folder nobody writes into (wait for that command to end, or give another path)",
        )
    if out_dir.exists():
        if not out_dir.is_dir():
            raise refuse("is not a folder", "a new or empty folder, or a previous run folder")
        entries = sorted(p.name for p in out_dir.iterdir())
        if entries and not force:
            raise refuse(
                "exists and is not empty",
                "a new or empty folder, or --force to replace a previous output",
            )
        if entries:
            foreign = [e for e in entries if e not in allowed]
            if marker not in entries or foreign:
                what = f"holds {excerpt(foreign[0])}" if foreign else f"has no {marker}"
                raise refuse(
                    f"{what}, so it is not a previous output of this command",
                    f"--force replaces only a folder of {', '.join(allowed)}",
                )
            for e in entries:
                if (out_dir / e).is_symlink():
                    raise refuse(f"holds a symlink {excerpt(e)}", "a folder with no symlinks")
    absolute = out_dir.absolute()
    if out_dir.exists():
        parent = absolute.parent  # the folder the replacement renames in
    else:
        parent = next(p for p in absolute.parents if p.exists())  # where mkdir starts
    if not parent.is_dir():
        raise refuse(f"{one_line(parent, 200)} is not a folder", "a path under a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise refuse(f"{one_line(parent, 200)} is not writable", "a writable place")
    return out_dir


def _live_writer(out_dir: Path) -> bool:
    """Whether a live writer holds a hidden new folder of ``out_dir`` (:func:`atomic_folder`)."""
    with contextlib.suppress(OSError):
        for entry in out_dir.parent.iterdir():
            if _ours(entry, _NEW, out_dir.name) is not None and _locked(entry):
                return True
    return False


@contextlib.contextmanager
def runtime_warnings() -> Iterator[list[str]]:
    """Collects the RuntimeWarnings (numpy's overflow, invalid value...) raised inside the block.

    Yields a list, filled at the end with one line per distinct warning and where it came from
    (``overflow encountered in matmul (lyapunov_monitor.py:31, 12 times)``), for a summary to
    report once instead of printing each. Other warnings pass through as they would.
    """
    import warnings

    found: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        try:
            yield found
        finally:
            counts: dict[str, int] = {}
            others = []
            for w in caught:
                if issubclass(w.category, RuntimeWarning):
                    key = f"{one_line(w.message, 120)} ({Path(w.filename).name}:{w.lineno}"
                    counts[key] = counts.get(key, 0) + 1
                else:
                    others.append(w)
    for w in others:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    found.extend(f"{key}, {n} time{'s' if n > 1 else ''})" for key, n in counts.items())


@contextlib.contextmanager
def signals_as_interrupt() -> Iterator[None]:
    """SIGTERM (``kill PID``) and SIGHUP (a closed terminal) stop the work as Ctrl-C does.

    Inside the block either signal raises KeyboardInterrupt in the main thread, so a run ends
    ``interrupted`` with its log kept, as on Ctrl-C. Outside the main thread it does nothing.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signals = [signal.SIGTERM, *([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])]
    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield
    finally:
        for s, handler_before in previous.items():
            signal.signal(s, handler_before)


def _folder_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o777 & ~mask


def is_nonempty_folder(path: str | Path) -> bool:
    """Whether ``path`` exists as something a run may not write into without ``force``."""
    path = Path(path)
    return path.exists() and (not path.is_dir() or any(path.iterdir()))


# --------------------------------------------------------------------------------------------
# Reading run folders.


def log_path(path: str | Path) -> Path:
    """The log.npz of a run folder, or the file itself; RunFolderError when there is none."""
    path = Path(path)
    if path.is_dir():
        log = path / "log.npz"
        if not log.is_file():
            raise RunFolderError(f"{path}: no log.npz in this folder (not a run folder)")
        return log
    if path.is_file():
        return path
    raise RunFolderError(f"{path}: no such run folder or log file")


def read_log(path: str | Path, signals: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """A log (a run folder's log.npz, or an .npz file) as a dict of arrays.

    Raises :class:`RunFolderError` (one line) when it is missing, unreadable, or lacks one of
    ``signals``.
    """
    file = log_path(path)
    try:
        with np.load(file, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise RunFolderError(f"{file}: not a log (an .npz of named arrays)")
            log = {k: data[k] for k in data.files}
    except RunFolderError:
        raise
    except Exception as e:  # np.load raises many kinds on a file that is not an npz
        raise RunFolderError(
            f"{file}: not a readable log.npz ({type(e).__name__}: {one_line(e, 120)})"
        ) from None
    missing = [k for k in signals if k not in log]
    if missing:
        raise RunFolderError(f"{file}: missing signal(s) {', '.join(missing)}")
    if signals and "t" in log:  # the asked-for signals sampled on the grid t, one row each
        t = log["t"]
        if t.ndim != 1:
            raise RunFolderError(f"{file}: 't' has shape {t.shape}; expected one dimension")
        for name in signals:
            a = log[name]
            if a.ndim not in (1, 2) or a.shape[0] != t.size:
                raise RunFolderError(
                    f"{file}: signal {name} has shape {a.shape}, which does not fit the grid "
                    f"of {t.size} samples (the log is damaged or not of satfault run)"
                )
    return log


def read_summary(run_dir: str | Path) -> dict[str, Any] | None:
    """A run folder's summary.json, or None when it is absent or unreadable."""
    with contextlib.suppress(OSError, ValueError):
        summary = json.loads((Path(run_dir) / "summary.json").read_text(encoding="utf-8"))
        if isinstance(summary, dict):
            return summary
    return None


def run_folder(run_dir: str | Path, needs: Sequence[str] = ("log.npz", "scenario.yaml")) -> Path:
    """``run_dir`` checked to be a run folder holding the files ``needs``; RunFolderError."""
    folder = Path(run_dir)
    if not folder.exists():
        raise RunFolderError(f"{folder}: no such run folder")
    if not folder.is_dir():
        raise RunFolderError(f"{folder}: not a folder (expected a run folder of satfault run)")
    for name in needs:
        if not (folder / name).is_file():
            raise RunFolderError(f"{folder}: no {name} in this folder (not a run folder)")
    return folder


# --------------------------------------------------------------------------------------------
# The --set language.


# Deepest nesting of lists and mappings in a scenario, a sweep file or a --set value: the
# schema nests a few levels; the bound is checked as the text is scanned, before PyYAML's
# composer (recursive) or any check of the package builds or walks the data.
MAX_YAML_DEPTH = 32


class YamlRefused(yaml.YAMLError):  # type: ignore[misc]  # PyYAML ships no types
    """What the scenario loader refuses in a YAML text's structure (no file name: the caller's
    message adds it): nesting deeper than :data:`MAX_YAML_DEPTH`, a key given twice."""


class _Loader(yaml.SafeLoader):  # type: ignore[misc]  # PyYAML ships no types
    """PyYAML's safe loader, also reading YAML 1.2 floats such as 1e-5 (YAML 1.1 wants 1.0e-5),
    refusing (:class:`YamlRefused`) nesting deeper than :data:`MAX_YAML_DEPTH` and a mapping
    that gives a key twice (PyYAML keeps the last in silence)."""

    # Nesting is counted by the scanner: each block level is an indentation it adds, each
    # flow level a `[` or `{` it opens.
    def add_indent(self, column: int) -> bool:
        added: bool = super().add_indent(column)
        if added:
            self._check_depth()
        return added

    def fetch_flow_collection_start(self, token_class: Any) -> None:
        super().fetch_flow_collection_start(token_class)
        self._check_depth()

    def _check_depth(self) -> None:
        if len(self.indents) + self.flow_level > MAX_YAML_DEPTH:
            raise YamlRefused(
                f"lists and mappings nested more than {MAX_YAML_DEPTH} levels deep (line "
                f"{self.line + 1}) are not allowed; at most {MAX_YAML_DEPTH} (the schema's "
                "fields nest a few)"
            )

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # `<<:` merges; a key given beside it overrides, as YAML says
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node.start_mark)
                except TypeError:
                    continue  # an unhashable key: the constructor names that error
                if first is not key_node.start_mark:
                    where = _places(first, key_node.start_mark)
                    raise YamlRefused(
                        f"the key {excerpt(key, 40)} is given twice ({where}); give each key once"
                    )
        return super().construct_mapping(node, deep=deep)


def _places(first: Any, second: Any) -> str:
    """Where a key given twice is: its two marks as lines (or columns of one line)."""
    if first.line == second.line:
        return f"line {first.line + 1}, columns {first.column + 1} and {second.column + 1}"
    return f"lines {first.line + 1} and {second.line + 1}"


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+][0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


# Largest scenario or sweep file, and largest --set value, read [bytes]: a scenario is a few
# kB; this refuses a huge file before YAML builds it in memory.
MAX_YAML_BYTES = 256 * 1024
MAX_VALUE_CHARS = 16 * 1024


def read_yaml_file(
    path: str | Path, label: str | None = None, error: type[BadInput] = BadInput
) -> str:
    """A YAML file's text, checked before it is parsed (one-line ``error`` otherwise).

    Refused: a file over :data:`MAX_YAML_BYTES`, text that is not UTF-8 (Latin-1, UTF-16...),
    YAML aliases and nesting too deep (:func:`refuse_unsafe_yaml`). ``label`` names the file in
    the messages.
    """
    path = Path(path)
    label = label or one_line(path, 200)
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise error(
                f"{label}: {size} bytes is not allowed; a file of at most {MAX_YAML_BYTES} bytes"
            )
        with path.open("rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except OSError as e:  # no permission, a folder, a name too long...
        raise error(f"{label}: cannot be read ({e.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{label}: not UTF-8 text (byte {e.start}); save the file as UTF-8") from None
    refuse_unsafe_yaml(text, label, error)
    return text


def refuse_unsafe_yaml(text: str, label: str, error: type[BadInput] = BadInput) -> None:
    """Refuses YAML aliases (``*name``), which let a small text expand without bound, and
    nesting deeper than :data:`MAX_YAML_DEPTH`, in one pass over the text's events that stops
    at the first.

    A text that is not YAML passes (the parser names that error later); so does an oversized
    one only through :func:`read_yaml_file` and :func:`parse_set`, which refuse it first.
    """
    if text in _SAFE_TEXTS:
        return
    try:
        for event in yaml.parse(text, Loader=_Loader):
            if isinstance(event, yaml.AliasEvent):
                raise error(
                    f"{label}: the YAML alias *{one_line(event.anchor, 40)} is not allowed; "
                    "write each value out (aliases can expand a small file without bound)"
                )
    except YamlRefused as e:
        raise error(f"{label}: {e}") from None
    except yaml.YAMLError:
        return
    _remember(_SAFE_TEXTS, text, True)


# The texts read in this process that passed refuse_unsafe_yaml, and what parse_yaml made of
# them (copied out on each call): a sweep's worker loads the same scenario text for every
# point. Texts up to YAML_MEMORY_CHARS, the oldest out past YAML_MEMORY_TEXTS.
YAML_MEMORY_TEXTS = 16
YAML_MEMORY_CHARS = 1 << 16
_SAFE_TEXTS: dict[str, bool] = {}
_PARSED: dict[str, Any] = {}


def _remember(memory: dict[str, Any], text: str, value: Any) -> None:
    if len(text) > YAML_MEMORY_CHARS:
        return
    while len(memory) >= YAML_MEMORY_TEXTS:
        del memory[next(iter(memory))]
    memory[text] = value


def parse_yaml(text: str, label: str = "YAML", error: type[BadInput] = BadInput) -> Any:
    """Parses YAML text with the scenario loader (safe, YAML 1.2 floats).

    Raises ``error`` naming ``label`` for nesting deeper than :data:`MAX_YAML_DEPTH` and for a
    key given twice in a mapping; ``yaml.YAMLError`` for text that is not YAML.
    """
    if text in _PARSED:
        return copy.deepcopy(_PARSED[text])
    try:
        value = yaml.load(text, Loader=_Loader)
    except YamlRefused as e:
        raise error(f"{label}: {e}") from None
    _remember(_PARSED, text, copy.deepcopy(value))
    return value


def parse_set(
    items: Sequence[str], where: Callable[[int], str] = lambda i: "--set"
) -> dict[str, Any]:
    """``FIELD.PATH=VALUE`` items (the value in YAML) as a dict of overrides, in order.

    ``where(i)`` names the i-th item in a message (``--set`` on the command line, ``set[i]`` in
    a sweep file). Raises :class:`BadInput`, one line.
    """
    overrides: dict[str, Any] = {}
    for i, item in enumerate(items):
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise BadInput(
                not_allowed(where(i), item, 'expected FIELD.PATH=VALUE, e.g. "duration=10"')
            )
        if len(text) > MAX_VALUE_CHARS:
            raise BadInput(
                not_allowed(where(i), item, f"a value of at most {MAX_VALUE_CHARS} characters")
            )
        label = f"{where(i)} {one_line(key.strip(), EXCERPT_CHARS)}"
        refuse_unsafe_yaml(text, label)
        try:
            overrides[key.strip()] = parse_yaml(text, label)
        except yaml.YAMLError:
            raise BadInput(not_allowed(where(i), item, "the value must be YAML")) from None
    return overrides


# --------------------------------------------------------------------------------------------
# Progress.


class ProgressBar:
    """A one-line progress bar: ``[#####.....] TEXT`` redrawn in place on a terminal.

    ``describe(done, elapsed_s)`` gives the text after the bar. It draws nothing for the first
    ``delay`` seconds and at most once per ``interval`` seconds (``step`` and ``close`` always
    draw once shown). ``stream`` defaults to stderr.
    """

    WIDTH = 30

    def __init__(
        self,
        total: float,
        describe: Callable[[float, float], str],
        *,
        delay: float = 0.0,
        interval: float = 0.0,
        stream: IO[str] | None = None,
    ) -> None:
        self._total, self._describe = total, describe
        self._delay, self._interval = delay, interval
        self._stream = stream
        self._start = time.perf_counter()
        self._last = -float("inf")
        self._shown = False

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._start

    def update(self, done: float, *, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and (now - self._start < self._delay or now - self._last < self._interval):
            return
        self._last = now
        frac = min(max(done / self._total, 0.0), 1.0) if self._total else 1.0
        filled = int(frac * self.WIDTH)
        stream = self._stream or sys.stderr
        text = self._describe(done, now - self._start)
        stream.write(f"\r[{'#' * filled}{'.' * (self.WIDTH - filled)}] {text}")
        stream.flush()
        self._shown = True

    def close(self) -> None:
        if self._shown:
            stream = self._stream or sys.stderr
            stream.write("\n")
            stream.flush()


# --------------------------------------------------------------------------------------------
# The bundled scenario files.


def bundled_dir() -> Path:
    """The folder of the bundled scenario and sweep files, found through the package.

    In an editable install it is the repository's ``diagrams/``; in a wheel,
    ``satfault_drake/scenarios/`` beside the installed modules.
    """
    try:
        return Path(str(importlib.resources.files(SCENARIOS_PACKAGE)))
    except ModuleNotFoundError:  # an install made before the scenarios were package data
        raise BadInput(
            f"the bundled scenarios ({SCENARIOS_PACKAGE}) are not installed: reinstall the "
            "package (pip install -e . in the checkout, or pip install satfault-drake)"
        ) from None


def bundled_names(prefix: str = "") -> list[str]:
    """The bundled files' names (stems of the .yaml files), sorted; those starting ``prefix``."""
    return sorted(p.stem for p in bundled_dir().glob(f"{prefix}*.yaml"))


def scenario_file(name: str | Path) -> Path | None:
    """The file a scenario (or sweep) argument names: a file path, or a bundled name.

    An existing file wins; otherwise a bare name (``fig3_proposed_sat_fault``, with or without
    ``.yaml``) is looked up among the bundled files. None when it is neither.
    """
    path = Path(name)
    if path.is_file():
        return path
    text = str(name)
    if path.name != text or not text:  # a path with folders: a file only
        return None
    stem = text[: -len(".yaml")] if text.endswith(".yaml") else text
    bundled = bundled_dir() / f"{stem}.yaml"
    return bundled if bundled.is_file() else None
