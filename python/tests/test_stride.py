"""The Python bindings against independent truths: finite differences of the kinematics, Newton's
law on the solved trajectories, the URDF's own masses, round trips, and the errors' fields."""
import json
import os
import threading
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import stride

SHARED = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "robots")
G = 9.81


def test_exceptions_form_a_hierarchy_and_carry_the_field_and_value():
    assert issubclass(stride.ScenarioError, stride.StrideError)
    assert issubclass(stride.RobotError, stride.StrideError)
    assert issubclass(stride.SolveError, stride.StrideError)
    with pytest.raises(stride.RobotError) as e:
        stride.Robot.builtin("atlas")
    assert e.value.field == "robot" and e.value.value == "atlas"
    with pytest.raises(stride.ScenarioError) as e:
        stride.generate("walk:3", ranges={"mu": [1.0, 0.5]})
    assert e.value.field == "family.ranges.mu" and "1" in e.value.value
    with pytest.raises(stride.ScenarioError) as e:
        stride.solve("walk", control="jets")
    assert e.value.field == "control" and e.value.value == "jets"
    with pytest.raises(stride.ScenarioError) as e:
        stride.Scenario.builtin("walk").with_intervals_per_second(-1.0)
    assert e.value.field == "intervals_per_second"
    with pytest.raises(stride.ScenarioError):
        stride.Scenario.from_dict({"name": "x"})
    with pytest.raises(stride.ScenarioError) as e:
        stride.solve("walk", settings={"sqp": {"max_iter": "many"}})
    assert "max_iter" in str(e.value)


def test_com_and_frame_jacobians_match_central_differences():
    # Step 1e-6 rad: truncation ~1e-12, rounding ~1e-10 on O(1) lengths; tolerance 1e-7.
    robot = stride.Robot.builtin("talos")
    q = robot.configuration("half_sitting")
    assert robot.nq == robot.nv + 1  # free flyer: a quaternion in q
    jc = robot.com_jacobian(q)
    jf = robot.frame_jacobian("left_foot", q)
    assert jc.shape == (3, robot.nv) and jf.shape == (6, robot.nv)
    np.testing.assert_allclose(jc[:, :3], np.eye(3), atol=1e-12)  # base translation, identity base
    h = 1e-6
    for j in range(6, robot.nv):  # the revolute joints: q index j + 1
        qp, qm = q.copy(), q.copy()
        qp[j + 1] += h
        qm[j + 1] -= h
        dc = (robot.com(qp) - robot.com(qm)) / (2 * h)
        np.testing.assert_allclose(jc[:, j], dc, atol=1e-7)
        dp = (robot.frame_placement("left_foot", qp)[1] - robot.frame_placement("left_foot", qm)[1]) / (2 * h)
        np.testing.assert_allclose(jf[:3, j], dp, atol=1e-7)
    assert robot.mass > 50 and "left_foot" in robot.frames


def test_urdf_robot_mass_is_the_sum_of_the_urdf_link_masses():
    data = os.path.join(SHARED, "example-robot-data", "robots", "talos_data")
    urdf = os.path.join(data, "robots", "talos_reduced.urdf")
    if not os.path.isfile(urdf):
        if os.environ.get("STRIDE_REQUIRE_SHARED", "0") not in ("", "0"):
            pytest.fail(f"{urdf} is absent but STRIDE_REQUIRE_SHARED is set")
        pytest.skip(f"{urdf} is absent")
    srdf = os.path.join(data, "srdf", "talos.srdf")
    robot = stride.Robot.from_urdf(urdf, srdf=srdf, package_root=SHARED)
    masses = [float(m.get("value")) for m in ET.parse(urdf).getroot().iter("mass")]
    assert robot.mass == pytest.approx(sum(masses), rel=1e-12)
    np.testing.assert_allclose(robot.configuration("half_sitting")[:3], [0, 0, 1.01927], atol=1e-9)
    with pytest.raises(stride.RobotError) as e:
        robot.frame_jacobian("no_such_frame")
    assert e.value.field == "frame" and e.value.value == "no_such_frame"
    # A URDF robot has no shipped mixtures: the solve runs without the occupancy term.
    sol = stride.solve("walk", robot=robot)
    assert sol.mass == pytest.approx(robot.mass, rel=1e-12)
    assert json.loads(sol.problem_json())["settings"]["occupancy"] is False


def test_walk_solution_obeys_newtons_law_and_round_trips():
    sol = stride.solve("walk")
    assert sol.converged and sol.status == "Converged", sol.message
    n = len(sol.time)
    for a in (sol.c, sol.c_dot, sol.L):
        assert a.shape == (n, 3)
    assert sol.controls.shape == (n, 6) and sol.phase.shape == (n,)
    assert sol.iterations == len(sol.log) - 1 or sol.iterations == len(sol.log)
    assert sol.timing["total"] > 0
    # Wrench control holds the force over an interval, so the CoM acceleration is constant there:
    # m (c_dot[i+1] - c_dot[i]) / dt = f_i + m g to the transcription's rounding (1e-6 of m g).
    m, c_dot, f, t, ph = sol.mass, sol.c_dot, sol.controls[:, :3], sol.time, sol.phase
    checked = 0
    for i in range(n - 1):
        dt = t[i + 1] - t[i]
        if ph[i] != ph[i + 1] or dt <= 0:
            continue
        acc = (c_dot[i + 1] - c_dot[i]) / dt
        np.testing.assert_allclose(m * acc, f[i] + m * np.array([0, 0, -G]), atol=1e-6 * m * G)
        checked += 1
    assert checked > 50
    # The CoM starts and ends at rest.
    assert np.abs(c_dot[0]).max() < 1e-9 and np.abs(c_dot[-1]).max() < 1e-6
    rec = sol.record("w")
    assert rec["id"] == "w" and rec["converged"] and rec["objective"] == pytest.approx(sol.objective)
    assert json.loads(sol.to_json())["sqp"]["iterations"] == sol.iterations
    assert sol.to_csv().splitlines()[0].startswith("time,phase,node,c_x")


def test_scenarios_round_trip_and_families_are_seeded():
    s = stride.Scenario.builtin("stairs-10cm", mu=0.9)
    assert stride.Scenario.from_dict(s.to_dict()) == s
    assert stride.Scenario.from_json(s.to_json()) == s
    a = stride.generate("walk:5", seed=3)
    assert [x.to_json() for x in a] == [x.to_json() for x in stride.generate("walk:5", seed=3)]
    assert [x.to_json() for x in a] != [x.to_json() for x in stride.generate("walk:5", seed=4)]
    b = stride.generate("stairs:4", seed=1, ranges={"robots": ["hrp2"], "steps": [2, 2]})
    assert all(x.robot == "hrp2" for x in b)
    assert all(x.phases == b[0].phases for x in b)


def test_solve_releases_the_gil_and_threads_agree_with_sequential_solves():
    # While a solve runs in a thread, the main thread keeps running Python code.
    ticks = 0
    th = threading.Thread(target=stride.solve, args=("long-steps",), kwargs={"single_thread": True})
    th.start()
    while th.is_alive():
        ticks += 1
        time.sleep(0.001)
    th.join()
    assert ticks > 10, ticks
    lib = stride.generate("walk:4", seed=7, ranges={"steps": [2, 3]})
    calls = []
    par = stride.solve_many(lib, jobs=2, progress=lambda d, n: calls.append((d, n)))
    seq = [stride.solve(s, single_thread=True) for s in lib]
    assert calls[-1] == (4, 4) and len(calls) == 4
    for p, s in zip(par, seq):
        assert p.status == s.status
        assert p.objective == pytest.approx(s.objective, rel=1e-9)


def test_mpc_steps_a_python_plant_along_the_plan():
    # The controller on its own plant model, stepped from Python: without a push the closed loop
    # stays within 1 cm of the plan over 2 s.
    mpc = stride.Mpc("walk", horizon=1.0)
    x = mpc.initial_state()
    assert x.shape == (9,)
    for _ in range(int(round(2.0 / mpc.control_period))):
        t = mpc.time
        u, info = mpc.step(x)
        assert u.shape == (6,) and info["qp_solved"]
        x = stride.plant_step(x, u, t, mpc.control_period, mpc.mass)
        assert np.linalg.norm(x[:3] - mpc.plan_state(mpc.time)[:3]) < 0.01
    with pytest.raises(stride.ScenarioError) as e:
        mpc.step(np.zeros(4))
    assert e.value.field == "state"


def test_local_batch_writes_folders_and_an_arrow_table(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import stride.batch

    lib = stride.generate("walk:3", seed=11, ranges={"steps": [2, 3]})
    t = stride.batch.local(lib, out=str(tmp_path), jobs=2, progress=True)
    assert isinstance(t, pa.Table) and t.num_rows == 3
    assert t.column_names == list(stride.batch.COLUMNS)
    for s, row in zip(lib, t.to_pylist()):
        assert row["id"] == s.name
        rec = json.loads((tmp_path / s.name / "record.json").read_text())
        assert rec["objective"] == pytest.approx(row["objective"]) and rec["status"] == row["status"]
        assert (tmp_path / s.name / "trajectory.csv").is_file()
    summary = stride.summarize(t.to_pylist())
    assert summary["cases"] == 3 and "cases" in summary["table"]
