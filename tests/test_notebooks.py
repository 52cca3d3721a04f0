"""The notebooks in notebooks/: committed with cleared outputs, and each runs top to bottom.

Each notebook is executed with nbclient in its quick mode (SATFAULT_NOTEBOOK_QUICK=1, read by its
first code cell: runs of 1.5-2 s, the stiff law-(6) run on a fixed step), with notebooks/ as the
working directory, as a user's Jupyter would run it. The executed copy stays in memory; the files
are never written.
"""

from __future__ import annotations

import re
from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = (
    "01_compose_the_diagram.ipynb",
    "02_paper_section4.ipynb",
    "03_fault_mid_run.ipynb",
    "04_touch_experiment.ipynb",
    "05_your_own_law.ipynb",
    "06_device_over_lcm.ipynb",
)
QUICK_ENV = "SATFAULT_NOTEBOOK_QUICK"
# Seconds per cell; a quick-mode cell takes at most ~10 s on an idle 2-core machine.
CELL_TIMEOUT = 300
IMAGE_TYPES = ("image/png", "image/svg+xml")


def read(name):
    return nbformat.read(NOTEBOOKS / name, as_version=4)


def code_cells(nb):
    return [cell for cell in nb.cells if cell.cell_type == "code"]


def execute(name, monkeypatch):
    """The notebook executed in quick mode (the kernel inherits this process's environment)."""
    monkeypatch.setenv(QUICK_ENV, "1")
    for attempt in (1, 2):
        nb = read(name)
        client = nbclient.NotebookClient(
            nb,
            timeout=CELL_TIMEOUT,
            kernel_name="python3",
            resources={"metadata": {"path": str(NOTEBOOKS)}},
        )
        try:
            client.execute()
            return nb
        except RuntimeError:
            # A kernel that did not come up (a port jupyter_client picked was taken by another
            # process before the kernel bound it) is tried once more; a failing cell is not.
            if attempt == 2 or any(cell.execution_count for cell in code_cells(nb)):
                raise
    raise AssertionError("unreachable")


def outputs(nb):
    return [output for cell in code_cells(nb) for output in cell.get("outputs", [])]


def stdout(nb):
    return "".join(
        o.get("text", "") for o in outputs(nb) if o.output_type == "stream" and o.name == "stdout"
    )


def check_ran(nb):
    errors = [o for o in outputs(nb) if o.output_type == "error"]
    assert not errors, [f"{o.ename}: {o.evalue}" for o in errors]
    images = [o for o in outputs(nb) if any(k in o.get("data", {}) for k in IMAGE_TYPES)]
    assert images, "the notebook showed no figure"
    assert "quick mode: True" in stdout(nb)
    return images


def test_the_notebooks_are_there():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == sorted(NAMES)


@pytest.mark.parametrize("path", sorted(NOTEBOOKS.glob("*.ipynb")), ids=lambda p: p.name)
def test_committed_notebook_has_cleared_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    cells = code_cells(nb)
    assert cells
    for k, cell in enumerate(cells):
        assert cell.get("outputs") == [], f"code cell {k} has outputs"
        assert cell.get("execution_count") is None, f"code cell {k} has an execution count"
    # The first code cell switches the quick mode on from the environment.
    assert f'os.environ.get("{QUICK_ENV}") == "1"' in cells[0].source


def test_01_composed_loop_runs_alike_on_every_backend(monkeypatch):
    nb = execute(NAMES[0], monkeypatch)
    images = check_ran(nb)
    # The Graphviz pictures of both loops (when `dot` is installed) and the matplotlib figures.
    assert any("image/png" in o.get("data", {}) for o in images)
    text = stdout(nb)
    # The composed wiring is the builder's (the notebook asserts it), and every backend ran.
    assert "connections among the plant and the law's blocks are the composed ones" in text
    for backend in ("symbolic", "python", "fused"):
        assert re.search(rf"^{backend} +: completed", text, re.M), backend
    # The notebook asserts the backends' agreement itself; read its printed deviation too.
    m = re.search(r"agree: max \|Δq\| = (\S+) rad", text)
    assert m, "no backend agreement printed"
    assert float(m.group(1)) < 1e-6
    assert "law (6): completed" in text


def test_02_paper_section4_prints_the_claims_table(monkeypatch):
    nb = execute(NAMES[1], monkeypatch)
    check_ran(nb)
    text = stdout(nb)
    assert "claim" in text and "measured" in text and "holds?" in text
    assert "QUICK MODE" in text


def test_03_fault_mid_run(monkeypatch):
    nb = execute(NAMES[2], monkeypatch)
    check_ran(nb)
    text = stdout(nb)
    assert "gated, K = K_δ = 100: completed" in text
    assert "ungated, K = K_δ = 0:" in text


def test_04_touch_experiment(monkeypatch):
    nb = execute(NAMES[3], monkeypatch)
    images = check_ran(nb)
    text = stdout(nb)
    assert "base parameters" in text
    for name in ("touch_law2_saturation", "touch_proposed_sat_fault"):
        assert f"{name}: completed" in text
    m = re.search(r"elbow torque changes sign (\d+) times per s", text)
    assert m, "no chatter count printed"
    assert int(m.group(1)) > 900
    # Figs. 6-7, the null-space figure, the chatter window and the shipped sweep figure.
    assert len(images) >= 5


def test_05_your_own_law(monkeypatch):
    nb = execute("05_your_own_law.ipynb", monkeypatch)
    check_ran(nb)
    text = stdout(nb)
    # the user's law on the three backends and the proposed law, all completed
    for backend in ("symbolic", "fused"):
        assert f"kelly_sat_fault [{backend}]: completed" in text
    assert "fig3_proposed_sat_fault [fused]: completed" in text
    # the notebook asserts the backends' agreement itself; read its printed deviation too
    m = re.search(r"backends agree: max \|Δq\| = (\S+) rad", text)
    assert m, "no backend agreement printed"
    assert float(m.group(1)) <= 2e-7  # the goldens' tolerance on q
    # the user's own block's and law's signals are in the log
    assert re.search(r"logged signals: .*tau_d.*tau_pd", text)


def test_06_device_over_lcm(monkeypatch):
    nb = execute("06_device_over_lcm.ipynb", monkeypatch)
    check_ran(nb)
    m = re.search(r"lockstep max \|Δq\| = (\S+) rad", stdout(nb))
    assert m, "no lockstep deviation printed"
    assert float(m.group(1)) <= 1e-6
