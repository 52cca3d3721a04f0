"""The performance page's table, made from the bench's JSON files in ``docs/bench/``.

Each ``docs/bench/*.json`` is a report written by ``satfault bench --out`` (its ``rows``, the
``arms`` of ``--arms`` or the ``realtime`` rows of ``--realtime``); at build time it becomes
``docs/_generated/bench_NAME.md``: the command, the date and the machine it records, and its
table as ``satfault bench`` prints it. The page includes those files, so a number on it is
one the bench measured.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from satfault_drake import bench
from satfault_drake.device import bench as realtime

KINDS = ("rows", "arms", "realtime")  # a bench report has one of these


def render(report: dict[str, Any]) -> str:
    """One report as Markdown: how it was measured, then the bench's own table."""
    machine = report.get("machine", {})
    load = ", ".join(f"{x:.2f}" for x in machine.get("load_average", ()))
    head = [
        f"Measured on {machine.get('date', 'an unrecorded date')} with",
        "",
        "```bash",
        report.get("command", "satfault bench"),
        "```",
        "",
        f"on {machine.get('cpus', '?')} CPUs ({machine.get('platform', '?')}, Python "
        f"{machine.get('python', '?')}), load average {load} when the bench started.",
        "",
    ]
    if "arms" in report:
        table = bench.format_arm_cost_table(report["arms"])
        if "monte_carlo" in report:
            table += "\n\n" + bench.format_monte_carlo_row(report["monte_carlo"])
    elif "realtime" in report:
        table = realtime.format_realtime_table(report["realtime"])
    else:
        table = bench.format_table(report)
    return "\n".join(head) + table + "\n"


def draw_timing(rows: list[dict[str, Any]], path: Path) -> bool:
    """The real-time rows' timing histograms (latency, compute, loop period), one panel each,
    a line per backend, drawn to ``path``; False when no row recorded them.

    Args:
        rows: A ``--realtime`` report's rows.
        path: The PNG to write.

    Returns:
        Whether a figure was written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    drawn = [r for r in rows if r.get("histograms")]
    if not drawn:
        return False
    fig = Figure(figsize=(12, 3.4), layout="constrained")
    FigureCanvasAgg(fig)
    titles = {
        "latency": "latency: status sent to command sent",
        "compute": "controller compute per status",
        "loop_period": "controller loop period",
    }
    for k, name in enumerate(realtime.HISTOGRAMS):
        ax = fig.add_subplot(1, len(realtime.HISTOGRAMS), k + 1)
        for row in drawn:
            edges = row["histogram_edges_us"]
            ax.stairs(row["histograms"][name], edges, label=row["backend"])
        if name == "latency":
            ax.axvline(realtime.REALTIME_TARGETS["latency_p99_us"], color="k", ls=":", lw=1)
        if name == "compute":
            ax.axvline(realtime.REALTIME_TARGETS["compute_p99_us"], color="k", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("µs")
        ax.set_title(titles[name], fontsize=10)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    return True


def generated(out: Path, report: Path) -> tuple[Path, Path]:
    """Where a report's page part and its timing figure are written at build time.

    Args:
        out: The generated files' folder (``docs/_generated``).
        report: The report, ``docs/bench/NAME.json``.

    Returns:
        ``out/bench_NAME.md`` and ``out/bench_NAME_timing.png``.
    """
    return out / f"bench_{report.stem}.md", out / f"bench_{report.stem}_timing.png"


def _generate(app: Any) -> None:
    docs = Path(app.srcdir)
    out = docs / "_generated"
    out.mkdir(exist_ok=True)
    for path in sorted((docs / "bench").glob("*.json")):
        report = json.loads(path.read_text())
        if not any(kind in report for kind in KINDS):
            continue  # not a bench report (suite.json: the test suite's time)
        page, figure = generated(out, path)
        page.write_text(render(report))
        if "realtime" in report:
            draw_timing(report["realtime"], figure)


def setup(app: Any) -> dict[str, Any]:
    app.connect("builder-inited", _generate)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
