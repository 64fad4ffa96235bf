"""baselines.experiments.setpoint_bound: the least error any controller can have after a jump, checked
against what the simulated robot does."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import omni_gym
from baselines.experiments import setpoint_bound
from omni_gym.rollout import run_episode


def test_reach_is_the_accelerate_then_cruise_distance():
    a, v = 4.0, 2.0  # full speed after 0.5 s, 0.5 m
    assert setpoint_bound.reach(np.array([0.25]), a, v)[0] == pytest.approx(0.125)
    assert setpoint_bound.reach(np.array([0.5]), a, v)[0] == pytest.approx(0.5)
    assert setpoint_bound.reach(np.array([1.5]), a, v)[0] == pytest.approx(0.5 + 2.0)


def test_the_limits_are_the_wheels_and_the_floors():
    env = gym.make("omni_gym/YoubotBaseTracking-v0")
    b = env.unwrapped.params.base
    a, v = setpoint_bound.limits(env, {})
    assert a == pytest.approx(9.81, rel=1e-3)  # μ = 1 binds before 4 τ_max / r / m ≈ 13.3 m/s²
    assert v == pytest.approx(b.wheel_no_load_speed * b.wheel_radius)
    assert setpoint_bound.limits(env, {"floor_friction": [0.5, 0.8]})[0] == pytest.approx(0.8 * 9.81, rel=1e-3)
    ideal = gym.make("omni_gym/YoubotBaseTracking-v0", wheel_model="ideal")
    mass = ideal.unwrapped.model.body_subtreemass[ideal.unwrapped.model.body("base_link").id]
    assert setpoint_bound.limits(ideal, {})[0] == pytest.approx(4 * b.wheel_torque_limit / b.wheel_radius / mass)


@pytest.mark.parametrize("gains", [{}, {"kp": 2000.0, "kd": 150.0}])
def test_no_controller_in_the_simulation_beats_the_bound(gains):
    """The bound is physics, so the simulated robot must respect it at every step: the paper's controller
    and a ten times stiffer one, on the rollers plant, are never closer to the setpoint than it allows
    (to the error they had left at the jump: the bound supposes the robot settled on the setpoint)."""
    env = gym.make("omni_gym/YoubotBaseTracking-v0", reference="setpoints", episode_duration=12.0)
    a_max, v_max = setpoint_bound.limits(env, {})
    start = []
    ep = run_episode(env, omni_gym.make_baseline(env, **gains), seed=1_000_123,
                     record=("reference", "position_error", "time"),
                     on_reset=lambda obs, info: start.append(info["base_pose"][:2].copy()))
    bound = setpoint_bound.error_bound(ep["reference"][:, :2], ep["time"], env.unwrapped.dt, a_max, v_max, start[0])
    assert np.count_nonzero(np.diff(ep["reference"][:, 0])) >= 1  # at least one jump after the first
    assert bound.max() > 0.5
    err = ep["position_error"]
    jumps = np.flatnonzero(np.linalg.norm(np.diff(ep["reference"][:, :2], axis=0), axis=1) > 0) + 1
    left = np.zeros_like(err)
    for k in jumps:
        left[k:] = err[k - 1]
    assert left.max() < 0.01
    assert np.all(err >= bound - left - 1e-9)
    # and a controller that fell short of it by a wide margin would be caught: the bound is not zero
    late = ep["time"] > 2.0
    assert np.sqrt(np.mean(bound[late] ** 2)) > 0.3 * np.sqrt(np.mean(ep["position_error"][late] ** 2))


def test_the_script_prints_the_best_possible_change(capsys):
    rc = setpoint_bound.main(["--scenarios", "nominal", "--episodes", "1", "--env-kwargs",
                              '{"episode_duration": 8.0}'])
    assert rc == 0
    out = capsys.readouterr().out
    m = re.search(r"\| nominal \| 9\.81 \| 2\.85 \| [\d.]+ \| (\d+) \| (\d+) \| ([+-]\d+) % \|", out)
    assert m, out
    base, bound, change = (float(m.group(i)) for i in (1, 2, 3))
    assert 0 < bound < base and change < 0


@pytest.mark.parametrize("argv, message", [
    (["--gains", "[1, 2]"], "--gains must be a JSON object"),
    (["--episodes", "0"], "--episodes must be at least 1"),
    (["--scenarios", "no_such_scenario"], "no_such_scenario"),
    (["--env-kwargs", '{"no_such_kwarg": 1}', "--scenarios", "nominal"], "no_such_kwarg"),
    (["--reference", "no_such_family", "--scenarios", "nominal"], "no_such_family"),
    (["--reference", "lissajous", "--episodes", "1", "--scenarios", "nominal", "--env-kwargs",
      '{"episode_duration": 3.0}'], "moves between jumps"),
])
def test_bad_input_is_refused_with_its_name(argv, message, capsys):
    assert setpoint_bound.main(argv) == 2
    assert message in capsys.readouterr().err
