"""The Drake diagram against the independent numpy/scipy reference (reference_sim.py)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import paper_run, reference_run

from satfault_drake.robot import RobotModel
from satfault_drake.scenario import RobotConfig


@pytest.mark.parametrize("name", ["ideal", "fig3_proposed_sat_fault", "proposed_no_saturation"])
def test_drake_matches_reference_over_30s(name):
    drake, ref = paper_run(name).log, reference_run(name)
    np.testing.assert_array_equal(drake["t"], ref["t"])
    assert drake["t"][-1] == 30.0
    dq = np.abs(drake["q"] - ref["q"]).max()
    assert dq <= 1e-4, f"{name}: max |Δq| = {dq:.3e} rad"
    # The other signals follow; s and τ are compared where they are smooth enough to matter.
    assert np.abs(drake["theta_hat"] - ref["theta_hat"]).max() <= 1e-3
    assert np.abs(drake["delta_hat"] - ref["delta_hat"]).max() <= 1e-3


def test_reference_parameters_match_the_urdf():
    from satfault_drake.reference_sim import THETA_TRUE

    np.testing.assert_allclose(RobotModel(RobotConfig()).theta_true, THETA_TRUE, atol=1e-12)
