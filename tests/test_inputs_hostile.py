"""Bad input that gave tracebacks (issue 27, items 8-11 and 20-22): deep nesting, lone
surrogates, numbers out of any physical range, a negative seed, the API given wrong types, keys
given twice, unphysical URDFs.

Each test reproduces the input and checks the promised outcome: exit status 2 and one line
naming the file, the field or the argument and what is allowed; no traceback; nothing written
(the folder hashed before and after). The commands run in this process (``cli.main``: an
exception it lets out fails the test with its traceback), and where Drake's own messages on
the real stderr matter, as a subprocess.
"""

from __future__ import annotations

import contextlib
import io
import os
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import DIAGRAMS, assert_one_line_error, satfault
from test_sweep_hostile import tree

from satfault_drake import (
    Scenario,
    ScenarioError,
    build_diagram,
    cli,
    load_log,
    load_scenario,
    simulate,
)
from satfault_drake.files import MAX_YAML_DEPTH, BadInput, RunFolderError, parse_set
from satfault_drake.scenario import dump_scenario
from satfault_drake.sweep import load_sweep

FIG3 = DIAGRAMS / "fig3_proposed_sat_fault.yaml"
MODELS = DIAGRAMS.parent / "satfault_drake" / "models"
# A refusal reads and checks text; the bound only catches a refusal that does the work it
# should have refused (the nesting took 11-17 s to fail before).
QUICK = 5.0


def main(*argv: object) -> tuple[int, str]:
    """``satfault ARGV`` in this process: the exit status and what it wrote on stderr."""
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main([str(a) for a in argv])
    return code, stderr.getvalue()


def refused(folder: Path, *argv: object, needles: tuple[str, ...]) -> float:
    """Runs ``satfault ARGV``; checks exit 2, one line with the needles, nothing written under
    ``folder``. Returns the seconds it took."""
    before = tree(folder)
    start = time.perf_counter()
    code, err = main(*argv)
    elapsed = time.perf_counter() - start
    assert code == 2, err
    assert_one_line_error(err, *needles)
    assert tree(folder) == before
    return elapsed


def run_argv(scenario: object, out: Path, *sets: str) -> list[object]:
    argv: list[object] = ["run", scenario, "--out", out, "--quiet", "--set", "duration=0.05"]
    for item in sets:
        argv += ["--set", item]
    return argv


# --------------------------------------------------------------------------------------------
# Item 8: nesting deeper than MAX_YAML_DEPTH, refused as the text is scanned.

NESTED = {
    "lists": lambda n: "a: " + "[" * n + "]" * n,
    "unclosed lists": lambda n: "a: " + "[" * n,
    "flow mappings": lambda n: "a: " + "{a: " * n + "1" + "}" * n,
    "block mappings": lambda n: "".join(" " * i + f"k{i}:\n" for i in range(n)) + " " * n + "x\n",
    "block lists": lambda n: "a:\n" + "".join(" " * (2 * i) + "-\n" for i in range(n)) + "  x\n",
}


@pytest.mark.parametrize("levels", [500, 5000])
@pytest.mark.parametrize("form", NESTED)
def test_deep_nesting_in_a_scenario_file_is_one_line_at_once(tmp_path, form, levels):
    text = NESTED[form](min(levels, 300) if form.startswith("block") else levels)
    path = tmp_path / "deep.yaml"
    path.write_text(text)
    elapsed = refused(
        tmp_path, *run_argv(path, tmp_path / "o"),
        needles=(f"{path}: ", f"nested more than {MAX_YAML_DEPTH} levels deep", "line "),
    )  # fmt: skip
    assert elapsed < QUICK


def test_deep_nesting_in_a_set_value_names_the_set(tmp_path):
    elapsed = refused(
        tmp_path, *run_argv(FIG3, tmp_path / "o", "description=" + "[" * 500),
        needles=("--set description: ", f"more than {MAX_YAML_DEPTH} levels"),
    )  # fmt: skip
    assert elapsed < QUICK


def test_deep_nesting_in_a_sweep_file_names_the_file(tmp_path):
    path = tmp_path / "deep_sweep.yaml"
    path.write_text("scenarios: " + "[" * 2000 + "]" * 2000 + "\n")
    refused(
        tmp_path, "sweep", path, "--out", tmp_path / "s",
        needles=(f"{path}: ", f"more than {MAX_YAML_DEPTH} levels"),
    )  # fmt: skip


def test_nesting_up_to_the_bound_reaches_the_schema_checks(tmp_path):
    # MAX_YAML_DEPTH levels in all (the top mapping is one): the structure passes, and the
    # schema names the field.
    inner = MAX_YAML_DEPTH - 1
    refused(
        tmp_path, *run_argv(FIG3, tmp_path / "o", "description=" + "[" * inner + "]" * inner),
        needles=("description: expected a string",),
    )  # fmt: skip
    with pytest.raises(BadInput, match="nested more than"):
        parse_set(["description=" + "[" * (MAX_YAML_DEPTH + 1)])


def test_deep_nesting_through_the_api_names_the_field():
    value: list = []
    for _ in range(5000):
        value = [value]
    with pytest.raises(ScenarioError, match=r"^initial\.q.*nested more than 32 levels"):
        load_scenario(FIG3, overrides={"initial.q": value})


# --------------------------------------------------------------------------------------------
# Item 9: text fields hold text.


@pytest.mark.parametrize(
    ("item", "field", "what"),
    [
        ('name="\\ud800"', "name:", "a lone surrogate"),
        ('name="a\\x07b"', "name:", "a control character"),
        ('robot.urdf="arm\\0.urdf"', "robot.urdf:", "a control character"),
        ('robot.end_effector_frame="\\udc80"', "robot.end_effector_frame:", "lone surrogate"),
        ('robot.package_paths=["ok", "\\x1b[31m"]', "robot.package_paths[1]:", "control"),
    ],
)
def test_a_text_field_that_is_not_text_is_one_line(tmp_path, item, field, what):
    refused(tmp_path, *run_argv(FIG3, tmp_path / "o", item), needles=(field, what))


def test_a_surrogate_is_refused_through_the_api_and_in_a_file(tmp_path):
    with pytest.raises(ScenarioError, match=r"^name: .*lone surrogate"):
        load_scenario(FIG3, overrides={"name": "run\ud800"})
    scenario = Scenario()
    scenario.name = "\udfff"
    with pytest.raises(ScenarioError, match=r"^name: .*lone surrogate"):
        build_diagram(scenario)
    path = tmp_path / "s.yaml"
    path.write_text('name: "\\ud800"\n')  # a YAML escape: the file itself is UTF-8
    with pytest.raises(ScenarioError, match=r"^name: .*lone surrogate"):
        load_scenario(path)


def test_a_description_may_span_lines_and_a_name_may_be_any_text():
    scenario = load_scenario(
        FIG3, overrides={"description": "line one\n\tline two\n", "name": "Müller–Ngo αβ"}
    )
    assert scenario.description == "line one\n\tline two\n"
    assert scenario.name == "Müller–Ngo αβ"


# --------------------------------------------------------------------------------------------
# Item 10: every number in a stated range.


@pytest.mark.parametrize(
    ("item", "allowed"),
    [
        ("controller.damping=1e200", "controller.damping: 1e+200 is not allowed; must be finite"),
        ("trajectory.amplitude=1e308", "trajectory.amplitude: [1e+308, 1e+308] is not allowed"),
        ("trajectory.center=[1e308,1]", "trajectory.center:"),
        ("trajectory.frequency=1e308", "trajectory.frequency:"),
        ("controller.gains.K=1e308", "controller.gains.K:"),
        ("controller.gains.K_s=[1e300,5]", "controller.gains.K_s:"),
        ("controller.tanh_epsilon=1e300", "controller.tanh_epsilon:"),
        ("controller.nu=1e300", "controller.nu:"),
        ("actuator.u_max=[1e300,25]", "actuator.u_max:"),
        ("actuator.fault_onset=1e300", "actuator.fault_onset:"),
        ("duration=1e300", "duration: 1e+300 is not allowed; must be > 0 and <= 1e+07 [s]"),
        ("robot.mass_scale=1e300", "robot.mass_scale:"),
        ("robot.plant_time_step=1e300", "robot.plant_time_step:"),
        ("time_model.period=1e300", "time_model.period:"),
        ("simulator.max_step_size=1e300", "simulator.max_step_size:"),
        ("simulator.target_realtime_rate=1e300", "simulator.target_realtime_rate:"),
        ("limits.stall_steps=100000000000000000000", "limits.stall_steps:"),
        ("duration=1" + "0" * 400, "a number within a float's range"),  # an integer
    ],
)
def test_a_number_out_of_its_range_is_one_line(tmp_path, item, allowed):
    refused(tmp_path, *run_argv(FIG3, tmp_path / "o", item), needles=(allowed, "is not allowed"))


def test_the_ranges_hold_for_the_device_sections(tmp_path):
    for item, field in [
        ("friction.viscous=[1e300,0]", "friction.viscous:"),
        ("friction.velocity_scale=1e-300", "friction.velocity_scale:"),
        ("sensing.cutoff_hz=1e300", "sensing.cutoff_hz:"),
        ("sensing.counts_per_revolution=[1e300,4096]", "sensing.counts_per_revolution:"),
    ]:
        sets = [item, "time_model.kind=sampled"]
        refused(tmp_path, *run_argv(FIG3, tmp_path / "o", *sets), needles=(field,))


# --------------------------------------------------------------------------------------------
# Item 11: the sweep's seed.

SWEEP = """scenarios: [{fig3}]
set: ["duration=0.05"]
axes:
  - {{field: "actuator.delta[0]", uniform: [0.0, 0.5]}}
mode: random
samples: 2
seed: {seed}
"""


@pytest.mark.parametrize("seed", ["-1", str(2**64), "-99999999999999999999999"])
def test_a_seed_out_of_range_is_one_line(tmp_path, seed):
    path = tmp_path / "sweep.yaml"
    path.write_text(SWEEP.format(fig3=FIG3, seed=seed))
    refused(
        tmp_path, "sweep", path, "--out", tmp_path / "s",
        needles=(f"seed: {seed} is not allowed", f"an integer in [0, {2**63 - 1}]"),
    )  # fmt: skip


def test_a_seed_in_range_is_taken():
    sweep = load_sweep(data=SWEEP.format(fig3=FIG3, seed=2**63 - 1))
    assert len(sweep.points) == 2


# --------------------------------------------------------------------------------------------
# Item 20: the public API: numpy values taken, wrong types refused naming the argument.


def test_numpy_overrides_are_taken_as_their_python_values():
    plain = load_scenario(
        FIG3,
        overrides={
            "duration": 0.5, "actuator.u_max": [10.0, 20.0], "limits.stall_steps": 100,
            "initial.q": [0.1, 1.2], "controller.law": "aux", "simulator.use_error_control": True,
        },
    )  # fmt: skip
    numpy = load_scenario(
        FIG3,
        overrides={
            "duration": np.float64(0.5), "actuator.u_max": np.array([10.0, 20.0]),
            "limits.stall_steps": np.int64(100), "initial.q": (np.float32(0.1), 1.2),
            "controller.law": np.str_("aux"), "simulator.use_error_control": np.bool_(True),
        },
    )  # fmt: skip
    assert numpy.initial.q[0] == pytest.approx(0.1, rel=1e-7)  # (a float32's 0.1)
    numpy.initial.q[0] = 0.1
    assert dump_scenario(numpy) == dump_scenario(plain)


def test_a_scenario_object_with_numpy_fields_builds_and_holds_python_values():
    scenario = load_scenario(FIG3, overrides={"duration": 0.05})
    scenario.duration = np.float64(0.05)
    scenario.actuator.u_max = np.array([20.0, 20.0])
    scenario.limits.stall_steps = np.int32(4000)
    built = build_diagram(scenario)
    assert built.scenario.actuator.u_max == [20.0, 20.0]
    assert type(scenario.duration) is float and type(scenario.limits.stall_steps) is int


def over(value: object) -> dict:
    return {"overrides": value}


MISUSE = [
    (build_diagram, ("fig3_proposed_sat_fault",), {}, ("build_diagram(scenario):", "a Scenario")),
    (build_diagram, (Scenario(),), {"robot": "arm"}, ("build_diagram(robot):", "RobotModel")),
    (load_scenario, (42,), {}, ("load_scenario(filename): 42", "str or pathlib.Path")),
    (load_scenario, (FIG3,), over(["duration=1"]), ("load_scenario(overrides):", "mapping")),
    (load_scenario, (FIG3,), over({1: 2}), ("load_scenario(overrides):", "dotted field paths")),
    (load_scenario, (FIG3,), over({"duration": object()}), ("duration: expected a number",)),
    (load_scenario, (FIG3,), over({"duration": 1 + 2j}), ("duration: expected a number",)),
    (load_scenario, (FIG3,), over({"initial.q": {1, 2}}), ("initial.q: expected a list",)),
    (load_scenario, (FIG3,), {"data": "duration: 1"}, ("give exactly one of filename and data",)),
    (load_scenario, (), {"data": b"duration: 1"}, ("load_scenario(data):", "YAML text")),
    (load_scenario, (FIG3,), {"validate_it": "yes"}, ("load_scenario(validate_it):",)),
    (simulate, ("fig3_proposed_sat_fault",), {}, ("simulate(scenario):", "a Scenario")),
    (simulate, (Scenario(),), {"out_dir": 7}, ("simulate(out_dir): 7",)),
    (simulate, (Scenario(),), {"force": "yes"}, ("simulate(force): 'yes'", "True or False")),
    (load_log, (3,), {}, ("load_log(run_dir): 3", "str or pathlib.Path")),
]


@pytest.mark.parametrize(("function", "args", "kwargs", "needles"), MISUSE)
def test_api_misuse_is_bad_input_naming_the_argument(function, args, kwargs, needles):
    with pytest.raises(BadInput) as caught:
        function(*args, **kwargs)
    message = str(caught.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, (needle, message)


def test_a_name_too_long_for_the_system_and_a_field_path_too_long_are_one_line(tmp_path):
    with pytest.raises(ScenarioError, match=r"cannot be read \(File name too long\)$"):
        load_scenario("a" * 5000)
    long_key = "description" + ".a" * 3000
    with pytest.raises(ScenarioError, match="a field path of at most 200 characters"):
        load_scenario(FIG3, overrides={long_key: 1})
    elapsed = refused(
        tmp_path, *run_argv(FIG3, tmp_path / "o", f"{long_key}=1"),
        needles=("field: 'description.a.a", "at most 200 characters"),
    )  # fmt: skip
    assert elapsed < QUICK


def test_a_scenario_object_with_a_wrong_type_is_refused_naming_the_field():
    scenario = Scenario()
    scenario.duration = "3"
    with pytest.raises(ScenarioError, match=r"^duration: expected a number, got '3'"):
        build_diagram(scenario)
    scenario = Scenario()
    scenario.controller.gains = {"K_s": [5.0, 5.0]}
    with pytest.raises(ScenarioError, match=r"^controller\.gains: expected a GainsConfig"):
        build_diagram(scenario)
    scenario = Scenario()
    scenario.controller.damping = 1e200  # a value the checks refuse, set after loading
    with pytest.raises(ScenarioError, match=r"^controller\.damping: "):
        simulate(scenario)
    with pytest.raises(RunFolderError, match="no such run folder"):
        load_log("no/such/run")


# --------------------------------------------------------------------------------------------
# Item 21: a key given twice.


def test_a_key_given_twice_in_a_scenario_file_names_it_and_both_lines(tmp_path):
    path = tmp_path / "twice.yaml"
    path.write_text("name: twice\nduration: 0.05\ncontroller:\n  law: ideal\n  law: aux\n")
    refused(
        tmp_path, *run_argv(path, tmp_path / "o"),
        needles=(f"{path}: the key 'law' is given twice (lines 4 and 5)",),
    )  # fmt: skip
    path.write_text("duration: 0.05\nname: a\n" + "# filler\n" * 30 + "duration: 10\n")
    refused(
        tmp_path, *run_argv(path, tmp_path / "o"),
        needles=("the key 'duration' is given twice (lines 1 and 33)",),
    )  # fmt: skip


def test_a_key_given_twice_in_a_set_mapping_names_it(tmp_path):
    refused(
        tmp_path, *run_argv(FIG3, tmp_path / "o", "controller.gains={K: 1, K: 2}"),
        needles=("--set controller.gains: the key 'K' is given twice (line 1, columns 2 and 8)",),
    )  # fmt: skip


def test_a_key_given_twice_in_a_sweep_file_names_it(tmp_path):
    path = tmp_path / "sweep.yaml"
    path.write_text(SWEEP.format(fig3=FIG3, seed=1) + "seed: 2\n")
    refused(
        tmp_path, "sweep", path, "--out", tmp_path / "s",
        needles=(f"{path}: the key 'seed' is given twice (lines 7 and 8)",),
    )  # fmt: skip


def test_keys_equal_in_value_count_as_one_key():
    # YAML's 1 and 1.0, or true and 1, are one key of the mapping they build: given twice.
    with pytest.raises(BadInput, match="given twice"):
        parse_set(["description={1: a, 1.0: b}"])
    with pytest.raises(BadInput, match="given twice"):
        parse_set(["description={true: a, 1: b}"])
    assert parse_set(["description={a: 1, b: 1}"]) == {"description": {"a": 1, "b": 1}}


# --------------------------------------------------------------------------------------------
# Item 22: URDFs Drake would take with a warning, or fail on at t = 0.


def urdf_with(tmp_path: Path, old: str, new: str) -> Path:
    text = (MODELS / "two_link.urdf").read_text()
    assert text.count(old) == 1
    path = tmp_path / "arm.urdf"
    path.write_text(text.replace(old, new))
    return path


LINK2_INERTIA = '<inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.12" iyz="0" izz="0.12"/>'


@pytest.mark.parametrize(
    "inertia",
    [
        '<inertia ixx="-1" ixy="0" ixz="0" iyy="0.12" iyz="0" izz="0.12"/>',
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="3"/>',  # 1 + 1 < 3
        '<inertia ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1"/>',  # not positive definite
        '<inertia ixx="nan" ixy="0" ixz="0" iyy="0.12" iyz="0" izz="0.12"/>',
    ],
)
def test_an_unphysical_inertia_is_refused_naming_the_link(tmp_path, inertia):
    urdf = urdf_with(tmp_path, LINK2_INERTIA, inertia)
    refused(
        tmp_path, *run_argv(FIG3, tmp_path / "o", f"robot.urdf={urdf}"),
        needles=("robot.urdf:", "link 'link2' has the inertia", "not physically valid"),
    )  # fmt: skip


def test_an_unphysical_inertia_gives_no_drake_warning(tmp_path):
    urdf = urdf_with(tmp_path, LINK2_INERTIA, LINK2_INERTIA.replace('ixx="1e-6"', 'ixx="-1"'))
    before = tree(tmp_path)
    proc = satfault(
        "run", FIG3, "--set", "duration=0.05", "--set", f"robot.urdf={urdf}",
        "--out", tmp_path / "o",
    )  # fmt: skip
    assert proc.returncode == 2
    assert_one_line_error(proc.stderr, "link 'link2'", "ixx=-1")
    assert "WARNING" not in proc.stderr
    assert tree(tmp_path) == before


def test_a_mimic_joint_is_refused_before_the_run(tmp_path):
    urdf = urdf_with(
        tmp_path,
        '<joint name="joint2" type="continuous">',
        '<joint name="joint2" type="continuous">\n    <mimic joint="joint1" multiplier="1"/>',
    )
    refused(
        tmp_path, *run_argv(FIG3, tmp_path / "o", f"robot.urdf={urdf}"),
        needles=(
            "robot.lock_joints:", "joint 'joint2' is a <mimic> of 'joint1'", "not locked",
        ),
    )  # fmt: skip
    assert not os.path.exists(tmp_path / "o")
