"""What the ``satfault`` commands share: exit statuses, errors, output checks, the parser's
parts, and the standard streams that cannot fail a command.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import io
import os
import sys
import textwrap
from collections.abc import Iterable
from pathlib import Path
from typing import IO, TYPE_CHECKING, NoReturn

import numpy as np

from satfault_drake import files
from satfault_drake.files import BadInput, check_output_file, one_line, safe_name, write_all_atomic

if TYPE_CHECKING:
    from satfault_drake.scenario import Scenario


EXIT_OK, EXIT_DIFFERENT, EXIT_BAD_INPUT, EXIT_STOPPED = 0, 1, 2, 3


def default_out_dir(name: str) -> Path:
    """runs/STAMP-NAME: the name made one safe folder name first (files.safe_name), so a
    scenario's name never leads out of runs/."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{stamp}-{safe_name(name)}"
    out, k = base, 1
    while os.path.lexists(out):
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def default_out_file(name: str, suffix: str = ".json") -> Path:
    """A new timestamped file under runs/, for a command whose --out was not given."""
    folder = default_out_dir(name)
    return folder.with_name(folder.name + suffix)


class CliError(BadInput):
    """Bad input to a command: reported as one line, exit status 2."""


class UsageError(CliError):
    """A command line argparse refused."""


def refuse_existing(
    paths: list[Path], force: bool, option: str = "--out", suffixes: tuple[str, ...] = ()
) -> list[Path]:
    """Output files checked before the work (files.check_output_file); returns them resolved.

    Each path is resolved (``..`` and links of its folders) before it is looked at, so the
    file checked is the file written.
    """
    resolved = [check_output_file(p, True, option, suffixes=suffixes) for p in paths]
    existing = [p for p, r in zip(paths, resolved, strict=True) if os.path.lexists(r)]
    if existing and not force:
        names = ", ".join(one_line(p, 200) for p in existing)
        verb = "exists" if len(existing) == 1 else "exist"
        raise CliError(f"{option}: {names} already {verb}; use --force to replace")
    return resolved


def write_outputs(contents: dict[Path, files.Content], force: bool) -> None:
    """The output files written at once; without ``force`` a file made there while the
    command worked is kept, and named in the command's words."""
    try:
        write_all_atomic(contents, replace=force)
    except FileExistsError as e:
        raise CliError(
            f"--out: {one_line(e.filename, 200)} was made while this command ran; allowed: "
            "another --out, or --force to replace it (nothing was written)"
        ) from None


# The signals of the log format the figures draw.
PLOTTED_SIGNALS = (
    "t",
    "q",
    "x",
    "x_d",
    "e",
    "tau_cmd",
    "tau_applied",
    "xi",
    "theta_hat",
    "delta_hat",
    "V",
)


def read_run(run_dir: Path) -> tuple[dict[str, np.ndarray], Scenario, dict | None]:
    """A run folder's log (with the plotted signals), resolved scenario and summary."""
    from satfault_drake.simulate import load_run

    run = load_run(run_dir, PLOTTED_SIGNALS)
    return run.log, run.scenario, run.summary


def warn_if_stopped(name: str, summary: dict | None) -> None:
    if summary and summary.get("status", "completed") != "completed":
        print(
            f"satfault: warning: {name} {summary['status']} at t = {summary.get('t_end')} s "
            f"({summary.get('reason', '')}); its figures end there",
            file=sys.stderr,
        )


def paper_scenarios_dir(names: Iterable[str]) -> Path:
    """The folder of the bundled scenario files, checked to hold ``names`` (stems)."""
    folder = files.bundled_dir()
    if not folder.is_dir():
        raise CliError(
            f"the paper's scenario files are not found: {folder} does not exist (reinstall "
            "the package, or re-plot prepared runs with --from RUNS_DIR)"
        )
    missing = [f"{n}.yaml" for n in names if not (folder / f"{n}.yaml").is_file()]
    if missing:
        raise CliError(f"{folder}: missing scenario file(s) {', '.join(missing)}")
    return folder


def command_line(args: argparse.Namespace) -> str:
    """The command as the user gave it, for a report that says how it was made."""
    import shlex

    return shlex.join(["satfault", *getattr(args, "argv", ())])


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``satfault: error: ...``) raised, not printed."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see '{self.prog} --help')")


def subparser(
    sub: argparse._SubParsersAction, name: str, help_text: str, description: str, epilog: str
) -> argparse.ArgumentParser:
    return sub.add_parser(
        name,
        help=help_text,
        description=textwrap.fill(description, width=88),
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


RUN_DIR_HELP = "a run folder (with log.npz and scenario.yaml)"


def one_output(
    parser: argparse.ArgumentParser, metavar: str, what: str, *, required: bool = False
) -> None:
    """The --out and --force options of a command that writes one file."""
    parser.add_argument(
        "--out",
        metavar=metavar,
        required=required,
        help=f"{what}; an existing file is refused unless --force",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")


def set_option(parser: argparse.ArgumentParser, applies_to: str) -> None:
    """The --set option of a command that runs scenarios, read as ``satfault run --set``.

    Args:
        parser: The command's parser.
        applies_to: What the overrides apply to, for the help (e.g. "every scenario it runs").
    """
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help=f"override a field of {applies_to} by its dotted path, the value in YAML, as "
        "satfault run --set (repeatable), e.g. --set duration=5",
    )


def os_error_message(e: OSError) -> str:
    if e.strerror and e.filename:
        return f"{e.filename}: {e.strerror}"
    return str(e)


class Stream(io.TextIOBase):
    """A standard stream that cannot fail the command: text its encoding cannot hold is
    written with backslash escapes, and a stream that is closed, full or a broken pipe
    drops what is written to it from then on (the command's work and its exit status do
    not depend on its messages)."""

    def __init__(self, stream: IO[str] | None) -> None:
        self._stream = stream

    @property
    def encoding(self) -> str:  # type: ignore[override]  # (TextIOBase's is a plain attribute)
        return getattr(self._stream, "encoding", None) or "utf-8"

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        stream = self._stream
        if stream is not None:
            try:
                try:
                    stream.write(text)
                except UnicodeEncodeError:
                    code = self.encoding
                    stream.write(text.encode(code, "backslashreplace").decode(code, "replace"))
                stream.flush()
            except (OSError, ValueError):  # (ValueError: a closed file)
                self._drop()
        return len(text)

    def flush(self) -> None:
        if self._stream is not None:
            try:
                self._stream.flush()
            except (OSError, ValueError):
                self._drop()

    def isatty(self) -> bool:
        try:
            return self._stream is not None and self._stream.isatty()
        except (OSError, ValueError):
            return False

    def fileno(self) -> int:
        if self._stream is None:
            raise OSError("the stream is closed")
        return self._stream.fileno()

    def _drop(self) -> None:
        """Stops writing; the process's own stream is pointed at the null device, so that
        what its buffer still holds goes there when Python flushes it at exit."""
        stream, self._stream = self._stream, None
        if stream is sys.__stdout__ or stream is sys.__stderr__:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                null = os.open(os.devnull, os.O_WRONLY)
                os.dup2(null, stream.fileno())  # type: ignore[union-attr]
                os.close(null)


def open_standard_fds() -> None:
    """Opens the null device on a standard descriptor (0, 1, 2) that is closed, so that no
    file the command opens takes its number (and a library's writes to stderr with it)."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
