"""Every scenario in diagrams/ against its golden log (tests/golden/NAME.npz).

The golden is the run downsampled to 0.1 s; the per-signal tolerances, and how they were
measured, are in satfault_drake/golden.py. Regenerate deliberately with
`satfault golden --update`, which prints what changed.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import DIAGRAMS, PAPER_RUN_BACKEND, ROOT, paper_run

from satfault_drake import golden, load_scenario
from satfault_drake.simulate import run_simulation

NAMES = golden.scenario_names(DIAGRAMS)
GOLDEN = ROOT / "tests" / "golden"
# The Touch with its device effects is slow: the suite checks the first seconds of its
# goldens (the whole run: `satfault golden NAME`), its whole run where it is computed compiled
# (below).
SHORT_S = {
    # law (2) on the 7-joint arm, chaotic: its golden is the Python blocks', its scenario's
    "iiwa14_law2_sat_fault": 2.5,
    # The Touch with its device effects: the friction's tanh and the noisy command take about
    # 16 integrator steps per 1 ms sample.
    "touch_law2_hardware": 3.0,
    "touch_proposed_hardware": 3.0,
}
# The runs the suite computes with the compiled backend (conftest.COMPILED_RUNS, where a C
# compiler is found): their whole run against the golden, and the default backend's first
# seconds too (DEFAULT_BACKEND_S, or as given here).
DEFAULT_BACKEND_S = 5.0
DEFAULT_BACKEND_PREFIX_S: dict[str, float | None] = {
    # law (6): its first second (under the saturation the default backend's run costs
    # seconds of CPU per simulated second). Its compiled whole run is checked here; the
    # default backend is held to the python blocks over 0.8 s (tests/test_backends.py) and
    # to the fused one over 0.3 s, the fused to the compiled over 0.3 s, and both to this
    # golden over 3 s (tests/test_fused.py, tests/test_compiled.py).
    "fig1_law6_saturation": 1.0,
    "touch_law2_hardware": 1.0,
    "touch_proposed_hardware": 1.0,
    # the 6- and 7-joint arms: none. Their scenario's backend, symbolic, takes minutes over
    # the stiff start on a loaded machine (the integrator's smallest steps, under the
    # saturation's torques); the python blocks give the other backends' log over its first
    # 0.02 s in tests/test_rnea_backends.py.
    "ur5e_proposed_sat_fault": None,
    "iiwa14_proposed_sat_fault": None,
}


def test_every_scenario_has_a_golden_and_they_are_small():
    assert NAMES, "no scenario files found"
    missing = [n for n in NAMES if not golden.golden_path(n, GOLDEN).is_file()]
    assert not missing, (
        f"no golden for {missing}: run `satfault golden --update {' '.join(missing)}`"
    )
    assert golden.total_size(GOLDEN) < 2e6


@pytest.mark.parametrize("name", NAMES)
def test_run_matches_its_golden(name):
    reference = golden.load_golden(name, GOLDEN)
    whole = name in PAPER_RUN_BACKEND or name not in SHORT_S
    if name in PAPER_RUN_BACKEND:
        duration = DEFAULT_BACKEND_PREFIX_S.get(name, DEFAULT_BACKEND_S)
    else:
        duration = SHORT_S.get(name)
    if duration is not None:  # the default backend's first seconds
        scenario = load_scenario(DIAGRAMS / f"{name}.yaml", overrides={"duration": duration})
        stop = int(np.searchsorted(reference["t"], duration + 1e-9))
        short = {k: v[:stop] for k, v in reference.items()}
        passed, report = golden.check_golden(name, run_simulation(scenario).log, short)
        assert passed, report
    if whole:
        passed, report = golden.check_golden(name, paper_run(name).log, reference)
        assert passed, report


def test_a_small_change_in_a_block_fails_with_scenario_signal_and_time():
    # K_s 5 -> 5.5 over the first 3 s of the Fig. 3 run must not pass as the golden.
    name = "fig3_proposed_sat_fault"
    scenario = load_scenario(DIAGRAMS / f"{name}.yaml", overrides={"duration": 3.0})
    reference = golden.load_golden(name, GOLDEN)
    stop = int(np.searchsorted(reference["t"], 3.0 + 1e-9))
    short = {k: v[:stop] for k, v in reference.items()}
    same = run_simulation(scenario).log
    assert golden.check_golden(name, same, short)[0]
    scenario.controller.gains.K_s = [5.5, 5.5]
    changed = run_simulation(scenario).log
    passed, report = golden.check_golden(name, changed, short)
    assert not passed
    assert f"scenario {name}" in report
    assert re.search(r"^FAIL q\s.* at t = [0-9.]+ s", report, re.M), report
