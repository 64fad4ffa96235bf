"""The residual authority (omni_gym.safety) and the robustness sweep (baselines.robustness)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import omni_gym
from baselines import robustness
from baselines.common import PRETRAINED, load_run, shipped_policies
from baselines.evaluate import phase_labels, run_episode
from omni_gym.config import ConfigError
from omni_gym.envs.base_tracking_v0 import BASE_OBSERVATION_STRUCTURE
from omni_gym.safety import ResidualAuthority
from omni_gym.wrappers import ResidualVectorWrapper, ResidualWrapper

BASE = "omni_gym/YoubotBaseTracking-v0"
WB = "omni_gym/YoubotWholeBodyTracking-v0"
_OFF = {k: sum(list(BASE_OBSERVATION_STRUCTURE.values())[:i]) for i, k in enumerate(BASE_OBSERVATION_STRUCTURE)}


def _obs(error=0.0, velocity_error=0.0, reference_speed=1.0, n=1):
    """Vehicle observations with a position error (m, along x), a velocity error and a reference speed."""
    o = np.zeros((n, sum(BASE_OBSERVATION_STRUCTURE.values())))
    o[:, _OFF["pose_error"]] = error
    o[:, _OFF["velocity_error"]] = velocity_error
    o[:, _OFF["reference_velocity"]] = reference_speed
    return o


def test_error_ramp_and_rise_rate():
    a = ResidualAuthority(1, 0.01, BASE_OBSERVATION_STRUCTURE, error_low=0.05, error_high=0.15, rise_time=0.1)
    g = [a(_obs(0.0))[0] for _ in range(12)]
    np.testing.assert_allclose(g[:10], np.arange(1, 11) / 10)  # ramps in over rise_time = 10 steps
    assert g[-1] == 1.0
    assert a(_obs(0.10))[0] == pytest.approx(0.5)  # halfway up the error ramp: falls at once
    assert a(_obs(0.20))[0] == 0.0
    a.reset()
    assert a.g[0] == 0.0 and a.ceiling[0] == 1.0


def test_a_slip_trip_hands_the_episode_to_the_baseline():
    """Wheel speeds whose odometry says 2 m/s forward while the base stands still: the filtered slip rises
    past slip_trip, and the residual stays off until the next episode, even once the wheels grip."""
    from omni_gym.plant import youbot_force_mapping

    mapping = youbot_force_mapping()
    a = ResidualAuthority(2, 0.01, BASE_OBSERVATION_STRUCTURE, slip_trip=1.8, slip_filter_time=0.1,
                          odometry=mapping.J_b_pinv)
    slipping = _obs(0.0, n=2)
    slipping[0, _OFF["wheel_velocities"]: _OFF["wheel_velocities"] + 4] = mapping.J_b.T @ np.array([2.0, 0.0, 0.0])
    for _ in range(100):
        g = a(slipping)
    assert g[0] == 0.0 and g[1] == 1.0 and a.slip[0] > 1.8
    for _ in range(100):
        g = a(_obs(0.0, n=2))  # gripping again: the trip holds for the episode
    assert g[0] == 0.0 and a.slip[0] < 0.1
    a.reset(np.array([True, False]))
    assert a(_obs(0.0, n=2))[0] == 1.0
    with pytest.raises(ValueError, match="odometry"):
        ResidualAuthority(1, 0.01, BASE_OBSERVATION_STRUCTURE, slip_trip=1.8)


def test_trips_lower_the_ceiling_for_the_episode():
    a = ResidualAuthority(2, 0.01, BASE_OBSERVATION_STRUCTURE, error_low=0.05, error_high=0.15, trip_factor=0.5)
    a(_obs(0.3, n=2))  # the start transient: above error_high before ever tracking is no trip
    assert (a.trips == 0).all()
    a(_obs(0.0, n=2))
    obs = _obs(0.0, n=2)
    obs[0, _OFF["pose_error"]] = 0.3  # robot 0 leaves the path while the residual acts
    a(obs)
    assert a.trips.tolist() == [1, 0] and a.ceiling.tolist() == [0.5, 1.0]
    assert a(_obs(0.0, n=2)).tolist() == [0.5, 1.0]
    a.reset(np.array([True, False]))
    assert a.ceiling.tolist() == [1.0, 1.0] and a.trips.tolist() == [0, 0]


def test_settling_fades_the_residual_at_a_setpoint():
    a = ResidualAuthority(1, 0.01, BASE_OBSERVATION_STRUCTURE, settle_error=0.05, settle_speed=1e-3)
    assert a(_obs(0.02, reference_speed=0.0))[0] == pytest.approx(0.4)
    assert a(_obs(0.01, reference_speed=0.0))[0] == 0.0  # at SETTLE_LATCH · settle_error: latched off
    assert a(_obs(0.03, reference_speed=0.0))[0] == 0.0  # noise on the error does not re-open it
    assert a(_obs(0.01, reference_speed=0.5))[0] == 1.0  # a moving reference: no fading, the latch opens
    assert a(_obs(0.03, reference_speed=0.0))[0] == pytest.approx(0.6)


def test_velocity_ramp_starts_once_the_robot_tracks():
    a = ResidualAuthority(1, 0.01, BASE_OBSERVATION_STRUCTURE, error_low=0.05, error_high=0.15,
                          velocity_error_low=0.1, velocity_error_high=0.2, velocity_filter_time=0.1)
    a(_obs(0.3, velocity_error=5.0))  # transient: not filtered yet
    assert a.velocity_error[0] == 0.0
    for _ in range(50):
        g = a(_obs(0.0, velocity_error=0.15))  # 0.15 m/s along x
    assert a.velocity_error[0] == pytest.approx(0.15)
    assert g[0] == pytest.approx(0.5)


@pytest.mark.parametrize("options, pattern", [
    ({"error_low": 0.1}, "go together"),
    ({"error_low": 0.2, "error_high": 0.1}, "below error_high"),
    ({"trip_factor": 0.5}, "needs the error ramp"),
    ({"error_low": 0.0, "error_high": 0.1, "trip_factor": 1.0}, "below 1"),
    ({"settle_error": float("nan")}, "settle_error"),
    ({"rise_time": "fast"}, "rise_time must be a number"),
    ({"speed": 1.0}, "unknown authority option"),
    ({"engage_high": 0.3}, "engage_low and engage_high go together"),
    ({"slip_low": 0.5}, r"slip_low and slip_high go together \(the slip ramp\)"),
    ({"velocity_error_low": 0.2, "velocity_error_high": 0.1}, r"velocity_error_low \(0.2\) must be below"),
    ({"velocity_error_low": -0.1, "velocity_error_high": 0.1}, r"velocity_error_low must be a finite number ≥ 0"),
    ({"engage_low": 0.3, "engage_high": 0.3}, r"engage_low \(0.3\) must be below engage_high"),
])
def test_bad_options_name_the_problem(options, pattern):
    with pytest.raises(ValueError, match=pattern):
        ResidualAuthority.from_options(options, 1, 0.01, BASE_OBSERVATION_STRUCTURE)


def test_zero_authority_is_the_baseline_and_vector_matches_single():
    """With g = 0 (a huge error ramp closed) the action is the baseline's, whatever the residual; the batched
    wrapper gives the single one's authority step by step."""
    opts = {"error_low": 0.0, "error_high": 1e-9}
    env = ResidualWrapper(gym.make(BASE, episode_duration=0.2), alpha=1.0, authority=opts)
    ref = ResidualWrapper(gym.make(BASE, episode_duration=0.2), alpha=0.0)
    obs, _ = env.reset(seed=3)
    ref.reset(seed=3)
    for _ in range(10):
        _, _, _, _, info = env.step(np.ones(3))
        _, _, _, _, info_ref = ref.step(np.zeros(3))
        assert info["residual_authority"] == 0.0
        np.testing.assert_array_equal(info["clipped_action"], info_ref["clipped_action"])
    opts = {"error_low": 0.05, "error_high": 0.15, "rise_time": 0.05, "velocity_error_low": 0.1,
            "velocity_error_high": 0.2}
    single = ResidualWrapper(gym.make(BASE, episode_duration=0.3), alpha=0.2, authority=opts)
    venv = ResidualVectorWrapper(gym.make_vec(BASE, num_envs=2, vectorization_mode="vector_entry_point",
                                              episode_duration=0.3), alpha=0.2, authority=opts)
    single.reset(seed=5)
    venv.reset(seed=[5, 6])
    for _ in range(30):
        _, _, _, _, info = single.step(np.full(3, 0.5))
        _, _, _, _, vinfo = venv.step(np.full((2, 3), 0.5))
        assert vinfo["residual_authority"][0] == pytest.approx(info["residual_authority"], abs=1e-9)


def test_authority_in_a_training_config_is_checked(tmp_path):
    from baselines.config import load_train_config

    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"env_id: {BASE}\nalgo: ppo\nn_timesteps: 10\nresidual: true\n"
                   "wrapper_kwargs: {authority: {error_low: 0.2, error_high: 0.1}}\n")
    with pytest.raises(ConfigError, match="wrapper_kwargs: authority: .*below error_high"):
        load_train_config(cfg)


def test_phase_labels():
    t = np.arange(1, 3001) * 0.01
    wb = phase_labels(WB, t, np.where(t <= 15.0, 1, 2), skip=10.0)
    assert set(wb[t <= 10.0]) == {"approach"} and set(wb[(t > 10.0) & (t <= 15.0)]) == {"hold"}
    assert set(wb[t > 15.0]) == {"tracking"}
    stage = np.where(t < 25.0, 1, np.where(t < 27.0, 2, 3))
    base = phase_labels(BASE, t, stage, skip=2.0)
    assert set(base[t <= 2.0]) == {"start"} and set(base[(t > 2.0) & (t < 25.0)]) == {"lemniscate"}
    assert set(base[(t >= 25.0) & (t < 27.0)]) == {"return"} and set(base[t >= 27.0]) == {"circle"}


def test_the_shipped_policies_are_named_in_the_pretrained_readme(tmp_path):
    shipped = shipped_policies()
    assert set(shipped) == set(omni_gym.ENV_IDS)
    for env_id, folder in shipped.items():
        assert load_run(folder).config.env_id == env_id
    bad = tmp_path / "pretrained" / "README.md"
    bad.parent.mkdir()
    bad.write_text("shipped: omni_gym/Nope-v0: x\n")
    with pytest.raises(ConfigError, match="unknown env id 'omni_gym/Nope-v0'"):
        shipped_policies(bad)


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_every_preset_point_is_a_valid_env(env_id):
    for factor, values in robustness.preset_values(env_id).items():
        for v in (values[0], values[-1]):
            env = gym.make(env_id, **robustness.mismatch_at(env_id, factor, v))
            env.reset(seed=0)
            env.close()
    mix = robustness.draw_mix(env_id, np.random.default_rng(0))
    gym.make(env_id, **mix).close()


def test_mismatch_at_keeps_the_sensing_unless_it_is_the_factor():
    m = robustness.mismatch_at(BASE, "floor_friction", 0.3)
    assert m["floor_friction"] == 0.3 and m["action_delay"] == [1, 2] and m["encoder_counts"] == 400
    assert robustness.mismatch_at(BASE, "action_delay", 5)["action_delay"] == 5
    with pytest.raises(ValueError, match="unknown factor 'ice'"):
        robustness.mismatch_at(BASE, "ice", 1.0)
    with pytest.raises(ValueError, match="action_delay takes whole numbers"):
        robustness.mismatch_at(BASE, "action_delay", 1.5)
    with pytest.raises(ValueError, match="floor_friction"):
        robustness.mismatch_at(BASE, "floor_friction", -1.0)


def test_the_authority_keeps_the_vehicle_residual_on_a_slippery_floor():
    """Physics, not formulas: on the paper's path on a floor of friction 0.3 (the training floor went down
    to 0.5) the residual as trained loses the path (79× the baseline's RMS error on this seed), and the
    shipped one, whose slip trip hands the episode to the paper's controller once the wheels spin, is
    within the issue's 1.1× of it (1.00× measured: the trip comes in the start transient)."""
    raw_path = PRETRAINED / "base_residual_ppo_smooth"
    assert load_run(shipped_policies()[BASE]).config.env_kwargs == load_run(raw_path).config.env_kwargs
    job = {"scenario": "fr0.3", "mismatch": robustness.mismatch_at(BASE, "floor_friction", 0.3),
           "seed": 1_000_300, "env_id": BASE, "skip": 2.0, "expert": None, "reference": "paper",
           "env_kwargs": load_run(raw_path).config.env_kwargs}
    base = run_episode({**job, "policy": "baseline", "path": None})["rms_position_error"]
    raw = run_episode({**job, "policy": "raw", "path": raw_path})
    safe = run_episode({**job, "policy": "safe", "path": shipped_policies()[BASE]})
    assert raw["rms_position_error"] > 3 * base
    assert safe["rms_position_error"] < 1.1 * base
    assert safe["mean_authority"] < 0.5


def test_the_shipped_whole_body_policy_holds_the_setpoint_under_sensor_noise():
    """Physics: with delay_noise's 2 mm of observation noise the residual as trained holds the setpoint
    about 8 mm off; the shipped one, whose settling latches off near the setpoint, within the issue's 1 mm
    (median over the hold phase; 0.6 mm measured) while keeping the residual's gain on the approach."""
    from omni_gym.config import load_scenario

    job = {"scenario": "delay_noise", "mismatch": load_scenario("delay_noise", WB), "seed": 1_000_400,
           "env_id": WB, "skip": 10.0, "expert": None,
           "env_kwargs": load_run(PRETRAINED / "wholebody_residual_ppo_imitation").config.env_kwargs}
    base = run_episode({**job, "policy": "baseline", "path": None})
    raw = run_episode({**job, "policy": "raw", "path": PRETRAINED / "wholebody_residual_ppo_imitation"})
    safe = run_episode({**job, "policy": "safe", "path": shipped_policies()[WB]})
    assert raw["phase_median_position_error"]["hold"] > 3e-3
    assert safe["phase_median_position_error"]["hold"] < 1e-3
    assert safe["rms_position_error"] < 0.6 * base["rms_position_error"]


def test_the_shipped_whole_body_policy_hands_a_very_slippery_floor_to_the_baseline():
    """Physics: on a floor of friction 0.2 (training went down to 0.5) the residual's faster approach
    slides; the shipped policy's slip trip (the wheels' odometry against the measured twist) hands the
    episode to the paper's controller. Over the 8 episodes of docs/results.md (seeds 1,000,200–207) it is
    within the issue's 1.1× of the baseline on average (1.02× measured) and no episode beyond 1.2× (the
    worst 1.12×: the rollers' contacts are chaotic there, and a late trip costs a few cm), where the
    residual as trained is 1.26× on the first of them."""
    ratios = []
    for k, seed in enumerate(range(1_000_200, 1_000_208)):
        job = {"scenario": "fr0.2", "mismatch": robustness.mismatch_at(WB, "floor_friction", 0.2), "seed": seed,
               "env_id": WB, "skip": 10.0, "expert": None,
               "env_kwargs": load_run(PRETRAINED / "wholebody_residual_ppo_imitation").config.env_kwargs}
        base = run_episode({**job, "policy": "baseline", "path": None})["rms_position_error"]
        safe = run_episode({**job, "policy": "safe", "path": shipped_policies()[WB]})
        ratios.append(safe["rms_position_error"] / base)
        assert safe["mean_authority"] < 0.5
        if k == 0:
            raw = run_episode({**job, "policy": "raw", "path": PRETRAINED / "wholebody_residual_ppo_imitation"})
            assert raw["rms_position_error"] > 1.2 * base
    assert np.mean(ratios) < 1.1, ratios
    assert max(ratios) < 1.2, ratios


def test_the_shipped_whole_body_policy_keeps_out_of_the_way_on_a_smooth_random_path():
    """Physics: on a `paths` reference (held-out seed) the paper's controller tracks to a few mm; the network,
    fitted on the paper's reference alone, is many times worse there as trained, and the shipped engage
    ramp keeps it out below the baseline's clamp: level with the baseline (7.6 against 6.0 mm measured)."""
    job = {"scenario": "nominal", "mismatch": "nominal", "seed": 1_000_101, "env_id": WB, "skip": 2.0,
           "expert": None, "reference": "paths",
           "env_kwargs": load_run(PRETRAINED / "wholebody_residual_ppo_imitation").config.env_kwargs}
    base = run_episode({**job, "policy": "baseline", "path": None})["rms_position_error"]
    raw = run_episode({**job, "policy": "raw", "path": PRETRAINED / "wholebody_residual_ppo_imitation"})
    safe = run_episode({**job, "policy": "safe", "path": shipped_policies()[WB]})
    assert base < 0.02
    assert raw["rms_position_error"] > 5 * base
    assert safe["rms_position_error"] < 1.5 * base
    assert 0 < safe["mean_authority"] < 0.2  # it acts in the approach only


def test_robustness_cli(tmp_path, capsys):
    out = tmp_path / "r"
    rc = robustness.main(["--env", BASE, "--policies", "baseline", f"safe:{shipped_policies()[BASE]}",
                          "--factor", "motor_strength", "--values", "1.0", "0.5", "--mix", "1", "--episodes", "1",
                          "--workers", "1", "--reference", "paper", "--out", str(out)])
    assert rc == 0
    data = json.loads((out / "results.json").read_text())
    assert data["reference"] == "paper"
    recs = data["episodes"]
    assert len(recs) == 2 * 3
    assert {(r["factor"], r["value"]) for r in recs} == {("motor_strength", 1.0), ("motor_strength", 0.5),
                                                         ("mix", 0.0)}
    assert all(r["phase_rms_position_error"]["lemniscate"] > 0 for r in recs)
    assert data["training_ranges"]["motor_strength"] == [0.8, 1.0]
    table = (out / "results.md").read_text()
    assert "| motor_strength | 0.5 |" in table and "Worst point of each policy" in table
    assert (out / "robustness_motor_strength.png").stat().st_size > 5_000
    assert robustness.main(["--env", BASE, "--factor", "ice", "--values", "1", "--out", str(out)]) == 2
    assert "unknown factor 'ice'" in capsys.readouterr().err
    assert robustness.main(["--env", BASE, "--out", str(out)]) == 2
    assert "nothing to run" in capsys.readouterr().err
    assert robustness.main(["--env", BASE, "--factor", "motor_strength", "--values", "1", "--reference",
                            "nowhere:Nothing", "--out", str(out)]) == 2
    assert "--reference nowhere:Nothing: cannot import it" in capsys.readouterr().err


def test_versus_baseline_pairs_episodes_by_seed():
    from baselines.evaluate import versus_baseline

    base = [{"seed": s, "rms_position_error": e} for s, e in ((1, 1.0), (2, 2.0), (3, 4.0))]
    mine = [{"seed": s, "rms_position_error": e} for s, e in ((3, 2.0), (1, 1.5), (2, 1.0), (9, 100.0))]
    vs = versus_baseline(mine, base)
    assert vs["episodes"] == 3  # seed 9 has no baseline episode: left out
    assert vs["change"] == pytest.approx(4.5 / 7.0 - 1)
    assert vs["worst_ratio"] == pytest.approx(1.5) and vs["share_worse"] == pytest.approx(1 / 3)
    assert versus_baseline(mine, []) is None


def test_settling_lets_the_residual_act_once_the_preview_sees_the_reference_leave():
    from omni_gym.envs.whole_body_tracking_v0 import whole_body_observation_structure

    st = whole_body_observation_structure(include_base_frame_errors=True, reference_preview=0.5)
    off = {k: sum(list(st.values())[:i]) for i, k in enumerate(st)}
    a = ResidualAuthority(1, 0.01, st, settle_error=0.05, settle_speed=1e-3)
    obs = np.zeros((1, sum(st.values())))
    obs[0, off["position_error"]] = 0.02
    obs[0, off["preview_position_error"]] = 0.02  # the reference 0.5 s ahead is the same setpoint
    assert a(obs)[0] == pytest.approx(0.4)
    obs[0, [off["position_error"], off["preview_position_error"]]] = 0.005
    assert a(obs)[0] == 0.0  # settled: latched off
    obs[0, off["preview_position_error"]] = 0.3  # ... and now it is 0.3 m away: the residual may anticipate
    assert a(obs)[0] == 1.0


def test_the_engage_ramp_lets_the_residual_act_on_large_errors_and_before_a_departure():
    """The engage ramp: off on small errors, on past engage_high; at a setpoint whose preview sees the
    reference leave, it reads the error against the previewed reference."""
    from omni_gym.envs.whole_body_tracking_v0 import whole_body_observation_structure

    st = whole_body_observation_structure(include_base_frame_errors=True, reference_preview=0.5)
    off = {k: sum(list(st.values())[:i]) for i, k in enumerate(st)}
    a = ResidualAuthority(1, 0.01, st, engage_low=0.1, engage_high=0.3, settle_speed=1e-3)
    obs = np.zeros((1, sum(st.values())))
    obs[0, off["reference_velocity"]] = 0.4  # a moving reference
    for e, g in ((0.05, 0.0), (0.2, 0.5), (0.5, 1.0), (0.1, 0.0)):
        obs[0, off["position_error"]] = obs[0, off["preview_position_error"]] = e
        assert a(obs)[0] == pytest.approx(g)
    obs[0, off["preview_position_error"]] = 0.6  # moving: the preview's error does not count
    assert a(obs)[0] == 0.0
    obs[0, off["reference_velocity"]] = 0.0  # at rest, and 0.5 s ahead the reference is 0.5 m away
    assert a(obs)[0] == 1.0
    obs[0, off["preview_position_error"]] = 0.1 + 5e-4  # at rest, and it stays there (under PREVIEW_REST)
    assert a(obs)[0] == 0.0
    ramp_only = ResidualAuthority(1, 0.01, BASE_OBSERVATION_STRUCTURE, engage_low=0.1, engage_high=0.3)
    assert ramp_only(_obs(0.25, reference_speed=0.0))[0] == pytest.approx(0.75)  # no preview: e alone
    assert ramp_only(_obs(np.nan))[0] == 0.0


def test_a_non_finite_reading_closes_the_authority_and_it_recovers():
    a = ResidualAuthority(1, 0.01, BASE_OBSERVATION_STRUCTURE, error_low=0.05, error_high=0.15,
                          velocity_error_low=0.1, velocity_error_high=0.2, velocity_filter_time=0.05,
                          slip_low=0.5, slip_high=1.0, odometry=np.zeros((4, 3)))
    a(_obs(0.0))
    assert a(_obs(0.0, velocity_error=np.nan))[0] == 0.0
    for _ in range(200):
        g = a(_obs(0.0))
    assert np.isfinite(a.velocity_error).all() and g[0] == 1.0


def test_a_partial_reset_leaves_the_other_rows_authority_alone():
    opts = {"error_low": 0.05, "error_high": 0.15, "rise_time": 0.04}
    venv = ResidualVectorWrapper(gym.make_vec(BASE, num_envs=2, vectorization_mode="vector_entry_point",
                                              autoreset_mode=gym.vector.AutoresetMode.DISABLED,
                                              episode_duration=5.0), alpha=0.1, authority=opts)
    venv.reset(seed=[1, 2])
    for _ in range(250):  # past the start transient: both rows track, full authority
        venv.step(np.zeros((2, 3)))
    before = venv.authority.state()
    assert (before["g"] == 1.0).all()
    venv.reset(options={"reset_mask": np.array([True, False])})
    assert venv.authority.g.tolist()[1] == 1.0 and venv.authority.g[0] < 1.0
    assert venv.authority.velocity_error[1] == before["velocity_error"][1]


@pytest.mark.parametrize("argv, pattern", [
    (["--policies", "baseline", "baseline", "--factor", "motor_strength", "--values", "1"], "given twice"),
    (["--policies", f"baseline:{PRETRAINED / 'base_residual_ppo_errors'}", "--factor", "motor_strength",
      "--values", "1"], "needs a name other than 'baseline'"),
    (["--factor", "action_delay", "--values", "inf"], "values must be finite"),
    (["--factor", "floor_friction", "--values", "0.5", "0.5"], "given twice"),
    (["--points", "2", "--factor", "floor_friction", "--values", "0.5"], "--points is for --preset"),
    (["--factor", "floor_friction", "--values", "0.5", "--env-kwargs", "[1]"], "JSON object"),
    (["--factor", "floor_friction", "--values", "0.5", "--env-kwargs", '{"wheel_modl": "ideal"}'], "env-kwargs"),
])
def test_robustness_bad_arguments(tmp_path, capsys, argv, pattern):
    assert robustness.main(["--env", BASE, "--out", str(tmp_path), *argv]) == 2
    assert pattern in capsys.readouterr().err
