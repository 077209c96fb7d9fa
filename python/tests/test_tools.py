"""The whole-body stage, occupancy learning and the wrench-cone tools from Python, each against a
property that holds independently of the implementation: the robot's own CoM along the returned
configurations, the geometry of a standing robot, and Coulomb friction."""
import numpy as np
import pytest

import stride

G = 9.81


def test_whole_body_configurations_carry_the_plan_com_within_the_reported_error():
    scenario = stride.Scenario.builtin("walk")
    robot = stride.Robot.builtin(scenario.robot)
    sol = stride.solve(scenario)
    assert sol.converged
    wb = sol.whole_body(robot, rate=100.0)
    q = wb.configurations
    assert q.shape == (len(wb.times), robot.nq)
    assert len(wb.joint_names) == robot.nq - 7
    assert wb.followed and wb.report["failures"] == []
    # Unit base quaternions (x y z w at columns 3..7): the IK integrates on the manifold.
    assert np.allclose(np.linalg.norm(q[:, 3:7], axis=1), 1.0, atol=1e-9)
    # The CoM computed by the robot model from the returned configurations against the solution's
    # c at the same instants. The plan between nodes is compared by linear interpolation of the
    # node values: 3 mm covers its error (|c''| <~ 3 m/s^2 over nodes 1/20 s apart: a h^2 / 8 < 1 mm).
    com = np.array([robot.com(qi) for qi in q])
    t, c = sol.time, sol.c
    planned = np.column_stack([np.interp(wb.times, t, c[:, i]) for i in range(3)])
    err = np.linalg.norm(com - planned, axis=1)
    assert wb.com_error_max < 0.01
    assert err.max() <= wb.com_error_max + 3e-3, (err.max(), wb.com_error_max)


def test_learned_occupancy_scores_feasible_coms_above_far_off_points():
    robot = stride.Robot.builtin("talos")
    occ = stride.learn_occupancy(robot, end_effectors=["left_foot"], samples=600, components=3, seed=5)
    assert occ.end_effectors == ["left_foot"] and occ.components("left_foot") == 3
    # Feasible CoMs: half-sitting and small joint perturbations of it, in the left foot's frame.
    rng = np.random.default_rng(0)
    q0 = robot.configuration("half_sitting")
    local = []
    for k in range(8):
        q = q0.copy()
        if k:
            q[7:] += rng.uniform(-0.05, 0.05, robot.nq - 7)
        r, p = robot.frame_placement("left_foot", q)
        local.append(r.T @ (robot.com(q) - p))
    local = np.array(local)
    near = occ.log_density("left_foot", local)
    # The same points 1 m above, or 1 m ahead: no stance of a 1.1 m-tall CoM reaches them.
    far = np.vstack([local + [0.0, 0.0, 1.0], local + [1.0, 0.0, 0.0]])
    away = occ.log_density("left_foot", far)
    assert near.min() > away.max() + 5.0, (near, away)
    # The model round-trips through its JSON.
    again = stride.Occupancy.from_json(occ.to_json())
    assert np.array_equal(again.log_density("left_foot", local), near)


def test_wrench_cone_contains_the_standing_wrench_and_not_a_force_beyond_friction():
    mu = 0.5
    cone = stride.ContactWrenchCone(stride.Scenario.builtin("walk", mu=mu), phase=0)
    assert len(cone.contacts) == 2
    m = 90.0
    y = np.array(cone.standing_wrench(m, 0.9))
    assert np.allclose(y[:3], [0.0, 0.0, m * G])
    assert cone.contains(y) and cone.contains_linear(y) and cone.inner_margin(y) > 0
    # The CoM the standing wrench holds (tau = c x f): a lateral force applied there.
    c = np.array([-y[4] / y[2], y[3] / y[2], 0.9])

    def lateral(s):
        f = np.array([s * m * G, 0.0, m * G])
        return np.concatenate([f, np.cross(c, f)])

    # 5 % of the weight sideways moves the ZMP 4.5 cm: still inside the feet.
    assert cone.contains(lateral(0.05))
    # Coulomb: the floor's tangential force is at most mu times the normal one, whatever the torques.
    out = lateral(2.0 * mu)
    assert not cone.contains(out) and not cone.contains_linear(out)
    assert cone.depth(out) > 0 and cone.inner_margin(out) < 0
    # The inner approximation lies inside the exact cone.
    for _ in range(40):
        w = y + np.concatenate([rng_normal(3) * 0.3 * m * G, rng_normal(3) * 0.1 * m * G])
        if cone.inner_margin(w) >= 0:
            assert cone.contains(w)
    with pytest.raises(stride.ScenarioError) as e:
        cone.contains([1.0, 2.0])
    assert e.value.field == "wrench"


_RNG = np.random.default_rng(1)


def rng_normal(n):
    return _RNG.standard_normal(n)
