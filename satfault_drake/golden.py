"""Golden logs: compact stored logs of the scenario files, and the check of a new run against one.

A golden is the run's log downsampled to every ``STRIDE``-th sample (0.1 s for the paper's
0.01 s log period), float64, in ``tests/golden/NAME.npz`` of a source checkout. A run matches
its golden when every signal is within the tolerance below, compared with
:func:`satfault_drake.compare.compare_logs`, the code behind ``satfault compare``.

Regenerating the goldens is a deliberate act (``satfault golden --update``, or
:func:`update_goldens`): it prints what changed against the goldens it replaces.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from satfault_drake.compare import CompareResult, LogMismatchError, compare_logs, format_report
from satfault_drake.files import bundled_dir, one_line, read_log, write_atomic

STRIDE = 10
# The goldens live in a source checkout, in tests/golden/ (relative to the folder the command
# runs in: the repository's root); an installed package has none.
GOLDEN_DIR = Path("tests") / "golden"

# Absolute tolerance per signal (SI units). Measured: each paper run at the scenario files'
# accuracy (1e-7, RK3) against the same run at accuracy 1e-9, on the golden samples, gives the
# integrator's own error; the largest over the continuous and the 1 kHz runs was
#   q 1.4e-8 rad, v 2.4e-6 rad/s, x and e 2.1e-8 m, s 2.1e-6 rad/s, tau 3.3e-4 N·m (ideal run,
#   torques of 1e3 N·m in the first 0.1 s), xi 5.3e-8, theta_hat 5.1e-6, delta_hat 1.8e-7,
#   V relative 5.9e-6 (V reaches 1e102 under saturation, through exp(K ||xi||), so V is
#   compared relatively).
# A tolerance is ten times that error: a rerun on another machine or library build perturbs
# the run at rounding level, far below what the integrator itself moves, while a change in the
# model or a gain (K_s 5 -> 5.5 moves q by about 1e-3 rad) fails by orders of magnitude.
ATOL: dict[str, float] = {
    "q": 2e-7,
    "v": 3e-5,
    "x": 3e-7,
    "x_d": 1e-12,
    "e": 3e-7,
    "s": 3e-5,
    "tau_cmd": 4e-3,
    "tau_applied": 4e-3,
    "xi": 6e-7,
    "theta_hat": 6e-5,
    "delta_hat": 2e-6,
}
V_RTOL = 6e-5
V_ATOL = 1e-9
# Scenario-specific tolerances, where a run is more sensitive than the paper's proposed ones.
# The law-(6) run winds up to ‖Θ̂‖ ≈ 940 and commands torques of 4e4 N·m; measured the same way
# its integrator error is q 5.2e-7 rad, v and x 6.1e-7, s 9.5e-6, tau_cmd 3.7e-3 N·m,
# tau_applied 6.6e-4 N·m, theta_hat 6.1e-4 (V relative 1.6e-7): ten times that again.
SCENARIO_ATOL: dict[str, dict[str, float]] = {
    "fig1_law6_saturation": {
        "q": 6e-6,
        "v": 7e-6,
        "x": 7e-6,
        "e": 7e-6,
        "s": 1e-4,
        "tau_cmd": 4e-2,
        "tau_applied": 7e-3,
        "theta_hat": 7e-3,
    }
}


class GoldenRunStoppedError(RuntimeError):
    """A scenario's run stopped early (diverged, failed, interrupted...): no golden is made
    of it. ``status`` is the run's (``satfault golden`` exits 3 with this one line)."""

    def __init__(self, name: str, summary: Mapping[str, object]) -> None:
        self.name, self.status = name, str(summary["status"])
        t_end = summary.get("t_end")
        when = f" at t = {t_end:.4g} s" if isinstance(t_end, float) else ""
        super().__init__(
            one_line(f"{name}: the run {self.status}{when}: {summary.get('reason', '')}")
        )


def downsample(log: Mapping[str, np.ndarray], stride: int = STRIDE) -> dict[str, np.ndarray]:
    """Every ``stride``-th sample of every signal, as float64."""
    return {name: np.asarray(value[::stride], dtype=np.float64) for name, value in log.items()}


def golden_path(name: str, golden_dir: Path = GOLDEN_DIR) -> Path:
    return Path(golden_dir) / f"{name}.npz"


def load_golden(name: str, golden_dir: Path = GOLDEN_DIR) -> dict[str, np.ndarray]:
    return read_log(golden_path(name, golden_dir))


def save_golden(name: str, log: Mapping[str, np.ndarray], golden_dir: Path = GOLDEN_DIR) -> Path:
    """Writes the downsampled log atomically; returns the golden's path."""
    return write_atomic(
        golden_path(name, golden_dir),
        lambda f: np.savez_compressed(f, **downsample(log)),  # type: ignore[arg-type]
    )


def check_golden(
    name: str, log: Mapping[str, np.ndarray], golden: Mapping[str, np.ndarray]
) -> tuple[bool, str]:
    """Compares a full-rate run log with its golden; returns (passed, report).

    The report names the scenario and, for each signal beyond its tolerance, the worst
    deviation and the time it occurs.
    """
    new = downsample(log)
    atol = {**ATOL, **SCENARIO_ATOL.get(name, {})}
    signals = [k for k in new if k not in ("t", "V")]

    def pick(data: Mapping[str, np.ndarray], keys: list[str]) -> dict[str, np.ndarray]:
        return {k: data[k] for k in ("t", *keys) if k in data}

    main: CompareResult = compare_logs(
        pick(new, signals), pick(golden, signals), atol={k: atol[k] for k in signals}
    )
    v_result = compare_logs(pick(new, ["V"]), pick(golden, ["V"]), V_ATOL, V_RTOL)
    passed = main.passed and v_result.passed
    report = f"scenario {name}:\n{format_report(main)}\n{format_report(v_result)}"
    return passed, report


def scenario_names(diagrams_dir: Path | None = None) -> list[str]:
    """The scenario files that have goldens: every YAML but sweep definitions in
    ``diagrams_dir`` (default: the bundled scenarios)."""
    folder = Path(diagrams_dir) if diagrams_dir is not None else bundled_dir()
    return sorted(p.stem for p in folder.glob("*.yaml") if not p.stem.startswith("sweep"))


def update_goldens(
    names: Iterable[str] | None = None,
    diagrams_dir: Path | None = None,
    golden_dir: Path = GOLDEN_DIR,
    echo: bool = True,
    overrides: Mapping[str, object] | None = None,
) -> dict[str, str]:
    """Reruns the scenarios and rewrites the goldens that changed; returns (and prints) what did.

    A golden the new run matches within tolerance is left untouched (not rewritten with
    differences at rounding level).

    Args:
        names: The scenarios (default: every one of ``diagrams_dir``).
        diagrams_dir: The folder of the scenario files (default: the bundled ones).
        golden_dir: The folder of the goldens.
        echo: Print each scenario's change.
        overrides: Field overrides applied to every scenario (``satfault golden --set``): the
            goldens written are then of the changed runs.

    Returns:
        Each scenario's change: "new", "unchanged ..." or "CHANGED" and the report.

    Raises:
        GoldenRunStoppedError: a run stopped early; its golden is not written (the goldens of the
            scenarios before it are).
    """
    from satfault_drake.scenario import load_scenario
    from satfault_drake.simulate import run_simulation

    folder = Path(diagrams_dir) if diagrams_dir is not None else bundled_dir()
    changes = {}
    for name in names if names is not None else scenario_names(folder):
        result = run_simulation(
            load_scenario(folder / f"{name}.yaml", overrides=dict(overrides or {}))
        )
        if result.summary["status"] != "completed":
            raise GoldenRunStoppedError(name, result.summary)
        path = golden_path(name, golden_dir)
        passed = False
        if path.is_file():
            try:
                passed, report = check_golden(name, result.log, load_golden(name, golden_dir))
            except LogMismatchError as e:  # another duration or log period: a new grid
                passed, report = False, f"scenario {name}: {e}"
            change = "unchanged (within tolerance; kept)" if passed else "CHANGED\n" + report
        else:
            change = "new"
        if not passed:  # a golden within tolerance stays as it is, byte for byte
            save_golden(name, result.log, golden_dir)
        changes[name] = change
        if echo:
            size = path.stat().st_size
            print(f"{name}: {change.splitlines()[0]} -> {path} ({size / 1e3:.0f} kB)")
            if change.startswith("CHANGED"):
                print("\n".join(change.splitlines()[1:]))
    return changes


def total_size(golden_dir: Path = GOLDEN_DIR) -> int:
    return sum(p.stat().st_size for p in Path(golden_dir).glob("*.npz"))
