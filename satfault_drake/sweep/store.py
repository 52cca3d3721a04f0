"""The output folder of a sweep and its results table (``results.csv``).

Nothing is written before the folder is checked: ``--out`` and everything in it must not be
a symlink (a sweep never writes through one), a folder of another sweep is refused unless
``force``, and the folder is locked (``flock`` on the folder itself, so no lock file) while the
sweep runs: a second sweep into it is refused in one line. Rows are appended, flushed and
synced as each run ends, so a killed sweep keeps every finished row; a last line cut short by
the kill is dropped and its point rerun. Any other row that is not this sweep's (garbage, an
edit) is refused in one line naming its line: nothing the user may have written is dropped.
When the sweep finishes, the table is rewritten in point order (atomically).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from satfault_drake.files import excerpt, one_line, write_atomic
from satfault_drake.sweep.config import (
    CLASS_COLUMN,
    DIGEST_PREFIX,
    RUN_COLUMNS,
    Sweep,
    SweepError,
)

RESULTS_FILE = "results.csv"
SWEEP_FILE = "sweep.yaml"
HEATMAP_FILE = "heatmap.png"
# A classified sweep's (satfault_drake/sweep/montecarlo.py): removed with the heat map.
CLASS_FILES = ("classes.csv", "classes.json", "boundary.png")
_TEXT_COLUMNS = ("scenario", "law", "status", "reason", "warnings", "class")
_STATUS_RE = re.compile(r"[a-z_]+")


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    return str(value)


def _parse_cell(column: str, text: str, text_columns: Iterable[str] = ()) -> Any:
    if column in _TEXT_COLUMNS or column in text_columns:
        return text
    if column == "point":
        return int(text)
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:  # a text axis's column, read without its sweep
        return text


def _open_nofollow(path: Path, flags: int) -> int:
    return os.open(path, flags | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o666)


def read_results(path: str | Path, text_columns: Iterable[str] = ()) -> list[dict[str, Any]]:
    """The rows of a sweep's results.csv, numbers as numbers (an empty cell is None).

    Args:
        path: The results.csv file.
        text_columns: The columns of text axes, read as text whatever they hold (a column that
            does not parse as numbers is read as text in any case).

    Returns:
        One dict per row, by column name.

    Raises:
        OSError: The file cannot be read.
    """
    text_columns = set(text_columns)
    with open(path, newline="", encoding="utf-8") as f:
        return [
            {k: _parse_cell(k, v, text_columns) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


def _key(row: dict[str, Any], sweep: Sweep) -> tuple[Any, ...]:
    return (
        str(row["scenario"]),
        int(row["point"]),
        *(a.value(row[a.column]) for a in sweep.axes),
    )


def _order(sweep: Sweep) -> Callable[[dict[str, Any]], tuple[int, int]]:
    """The sort key of point order: by point, then the scenarios in the sweep's order."""
    index = {s.name: i for i, s in enumerate(sweep.scenarios)}
    return lambda row: (int(row["point"]), index[row["scenario"]])


class Table:
    """results.csv opened for appending; each row is written, flushed and synced at once."""

    def __init__(self, path: Path, columns: list[str]) -> None:
        fd = _open_nofollow(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        self._file = open(fd, "a", newline="", encoding="utf-8")  # noqa: SIM115
        self._writer = csv.writer(self._file)
        self._columns = columns
        if os.fstat(fd).st_size == 0:
            self._write(columns)

    def _write(self, cells: list[str]) -> None:
        self._writer.writerow(cells)
        self._file.flush()
        os.fsync(self._file.fileno())

    def append(self, row: dict[str, Any]) -> None:
        self._write([_cell(row.get(c)) for c in self._columns])

    def close(self) -> None:
        self._file.close()


def rewrite_in_order(sweep: Sweep, path: Path, rows: list[dict[str, Any]]) -> None:
    """results.csv rewritten with ``rows`` in point order (atomically)."""
    import io

    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(sweep.columns)
    for row in sorted(rows, key=_order(sweep)):
        writer.writerow([_cell(row.get(c)) for c in sweep.columns])
    write_atomic(path, buffer.getvalue())


# --------------------------------------------------------------------------------------------
# The output folder.


def _stored_digest(path: Path) -> str | None:
    with contextlib.suppress(OSError, UnicodeDecodeError, IndexError):
        with open(_open_nofollow(path, os.O_RDONLY), encoding="utf-8") as f:
            first = f.readline(200)
        if first.startswith(DIGEST_PREFIX):
            return first[len(DIGEST_PREFIX) :].strip()
    return None


def _refuse_symlinks(out: Path) -> None:
    """--out, or anything inside it, a symlink: refused (a sweep never writes through one)."""
    if out.is_symlink():
        raise SweepError(
            f"--out {one_line(out, 200)}: is a symlink; allowed: a real folder (a sweep never "
            "writes through a symlink)"
        )
    if not out.exists():
        return
    if not out.is_dir():
        raise SweepError(f"--out {one_line(out, 200)}: exists and is not a folder")
    for entry in sorted(out.iterdir()):
        if entry.is_symlink():
            raise SweepError(
                f"--out {one_line(out, 200)}: {excerpt(entry.name)} inside it is a "
                "symlink; allowed: a folder with no symlinks (a sweep never writes through one)"
            )


def check_folder(sweep: Sweep, out: Path, force: bool) -> bool:
    """Checks the output folder, writing nothing; True when --force must set old results aside."""
    _refuse_symlinks(out)
    if not out.exists() or not any(out.iterdir()):
        return False
    stored = _stored_digest(out / SWEEP_FILE)
    if stored == sweep.digest:
        return False  # the same sweep: resume
    if not force:
        what = "another sweep" if stored else "files that are not a sweep's"
        raise SweepError(
            f"--out {one_line(out, 200)}: holds {what} (the digest in {SWEEP_FILE} differs); "
            "allowed: the same sweep (to resume it), a new or empty folder, or --force to start "
            "this one there (the old results.csv is kept beside it)"
        )
    return True


@contextlib.contextmanager
def locked_folder(
    sweep: Sweep, out: Path, force: bool, note: Callable[[str], None]
) -> Iterator[None]:
    """The output folder, checked, made and locked for the sweep (another sweep is refused)."""
    check_folder(sweep, out, force)
    out.mkdir(parents=True, exist_ok=True)
    flags = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    fd = os.open(out, flags)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(
                f"--out {one_line(out, 200)}: another sweep is running into this folder (it "
                "holds its lock); allowed: a folder no sweep is writing into (wait for that one "
                "to end, or give another --out)"
            ) from None
        # Checked again under the lock: the folder may have changed while it was taken.
        if check_folder(sweep, out, force):
            _set_aside(out, note)
        yield
    finally:
        os.close(fd)


def _set_aside(out: Path, note: Callable[[str], None]) -> None:
    """--force: the previous results.csv kept under another name, the old heat map removed."""
    results = out / RESULTS_FILE
    if results.exists():
        tag = (_stored_digest(out / SWEEP_FILE) or "unknown")[:12]
        kept = out / f"results-replaced-{tag}-{time.strftime('%Y%m%d-%H%M%S')}.csv"
        results.rename(kept)
        note(f"--force: the previous results are kept as {kept}")
    for name in (HEATMAP_FILE, *CLASS_FILES):
        (out / name).unlink(missing_ok=True)


def _repair_tail(path: Path) -> None:
    """Drops a last line cut short by a kill while it was being written."""
    fd = _open_nofollow(path, os.O_RDWR)
    with open(fd, "r+b") as f:
        data = f.read()
        if data and not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)


def _garbage(results: Path, line: int, why: str) -> SweepError:
    return SweepError(
        f"{one_line(results, 200)}: line {line} is not a row of this sweep ({why}); allowed: "
        "the rows this sweep wrote (delete that line to run its point again, or move "
        f"{RESULTS_FILE} away to start over)"
    )


def _with_class(columns: list[str]) -> list[str]:
    """The columns of the same sweep with ``classify`` (the class after the run's columns)."""
    if CLASS_COLUMN in columns:
        return list(columns)
    at = columns.index(RUN_COLUMNS[-1]) + 1
    return [*columns[:at], CLASS_COLUMN, *columns[at:]]


def header_of(results: Path) -> list[str] | None:
    """The header of results.csv, or None when there is none."""
    if not results.exists():
        return None
    with open(_open_nofollow(results, os.O_RDONLY), newline="", encoding="utf-8") as f:
        return next(csv.reader(f), None)


def finished_rows(sweep: Sweep, results: Path, known: set[tuple[Any, ...]]) -> list[dict[str, Any]]:
    """The rows of an earlier run of this sweep, each point once; SweepError on a bad row."""
    if not results.exists() or results.stat().st_size == 0:
        return []
    _repair_tail(results)
    text_columns = {a.column for a in sweep.axes if a.is_text}
    numeric = set(sweep.columns) - set(_TEXT_COLUMNS) - text_columns - {"point"}
    rows, seen = [], set()
    try:
        with open(_open_nofollow(results, os.O_RDONLY), newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                return []
            # The same sweep with or without `classify` (the classes are recomputed).
            without_class = [c for c in sweep.columns if c != CLASS_COLUMN]
            if header not in (without_class, _with_class(sweep.columns)):
                raise SweepError(
                    f"{one_line(results, 200)}: its columns are not this sweep's; move it away "
                    "or use another --out"
                )
            for cells in reader:
                line = reader.line_num
                if len(cells) != len(header):
                    raise _garbage(results, line, f"{len(cells)} cells, not {len(header)}")
                raw = dict(zip(header, cells, strict=True))
                if not raw["point"].isdigit():
                    why = f"point {excerpt(raw['point'])} is not a number"
                    raise _garbage(results, line, why)
                if not _STATUS_RE.fullmatch(raw["status"]):
                    why = f"status {excerpt(raw['status'])}"
                    raise _garbage(results, line, why)
                row: dict[str, Any] = {}
                for column, text in raw.items():
                    value = _parse_cell(column, text, text_columns)
                    if column in numeric and isinstance(value, str):
                        why = f"{column}: {excerpt(text)} is not a number"
                        raise _garbage(results, line, why)
                    row[column] = value
                key = _key(row, sweep)
                if key not in known:
                    raise _garbage(results, line, "no such point in this sweep")
                if key not in seen:
                    seen.add(key)
                    rows.append(row)
    except (csv.Error, UnicodeDecodeError) as e:
        raise SweepError(
            f"{one_line(results, 200)}: not a results table ({one_line(e, 120)}); allowed: "
            f"the table this sweep wrote (move {RESULTS_FILE} away to start over)"
        ) from None
    return rows
