"""Property-based tests (hypothesis): bad input gets the documented error or the documented clipping.

What the code documents, and what is checked here for generated input:

- actions (``YoubotEnv._check_action`` / ``_apply_action``): anything numpy converts to float64 with the
  action space's shape is accepted; entries beyond [−1, 1], however large, are clipped to the box
  (``info["clipped_action"]``, ``info["action_clipped"]``) and the step is exactly the step of the clipped
  action; non-finite entries raise ``ValueError`` naming their indices and leave the simulation untouched;
  a wrong shape raises ``ValueError`` naming the expected shape; non-numeric input raises ``ValueError``;
- env keyword arguments: a bad value raises ``ValueError`` (or ``TypeError`` for an unknown argument or a
  wrong type); anything accepted gives finite observations inside the observation space and finite
  rewards, or the documented divergence flag, never a crash from inside MuJoCo;
- scenario files (``omni_gym.config.load_scenario``): anything invalid raises ``ConfigError`` naming the
  file; anything accepted builds an env that runs as above.

Bugs found (each fixed; a regression test at the end of the file holds the exact reproducer, and the
generators above now cover those inputs too): scenario files not in UTF-8, scenario keys of mixed types,
non-finite reset noise, reward weights and task parameters, render_fps 0 for long control periods, unbounded
physics_dt, action_delay and noise, and actions numpy cannot convert cleanly (huge ints, complex, strings).

Examples are few (``max_examples`` 25-60) and one env per test function and parameter set is built and
reused (reset to the same seed before each example), so the file runs in about 20 s.
"""

from __future__ import annotations

import math
import re
import signal
import tracemalloc
from functools import cache
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.envs.registration import load_env_creator
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays, from_dtype

import omni_gym  # noqa: F401  (registers the environments)
from omni_gym.config import ConfigError, load_scenario
from omni_gym.envs.mismatch import MAX_ACTION_DELAY, MAX_OBS_NOISE_STD, MISMATCH_KEYS
from omni_gym.envs.youbot_env import MAX_RESET_NOISE_SCALE, PHYSICS_DT_RANGE

pytestmark = pytest.mark.filterwarnings("error")

ENV_IDS = sorted(env_id for env_id in gym.registry if env_id.startswith("omni_gym/"))
BASE_ID = "omni_gym/YoubotBaseTracking-v0"
WB_ID = "omni_gym/YoubotWholeBodyTracking-v0"
NAN, INF = float("nan"), float("inf")

SETTINGS = settings(max_examples=40, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

env_ids = pytest.mark.parametrize("env_id", ENV_IDS, ids=lambda s: s.removeprefix("omni_gym/"))
wheel_models = pytest.mark.parametrize("wheel_model", ["rollers", "ideal"])
action_modes = pytest.mark.parametrize("action_mode", ["wrench", "wheel_torque"])


def env_class(env_id: str):
    """The env's class itself: ``gymnasium.make`` would warn (an error here) before the env sees some
    bad arguments."""
    return load_env_creator(gym.spec(env_id).entry_point)


@cache
def shared_env(env_id: str, wheel_model: str, action_mode: str) -> gym.Env:
    """One env per parameter set, reused by every example (each starts with ``reset(seed=0)``)."""
    return env_class(env_id)(wheel_model=wheel_model, action_mode=action_mode)


def sim_state(env: gym.Env) -> tuple[float, bytes, bytes, bytes]:
    d = env.unwrapped.data
    return d.time, d.qpos.tobytes(), d.qvel.tobytes(), d.act.tobytes()


def assert_healthy_step(env: gym.Env, out: tuple) -> None:
    """A step's outputs are finite and inside the spaces, or the step is the documented divergence."""
    obs, reward, terminated, truncated, info = out
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float64
    assert np.isfinite(obs).all(), f"non-finite observation {obs}"
    assert env.observation_space.contains(obs), f"observation outside the space: max |obs| {np.abs(obs).max()}"
    assert isinstance(reward, float) and math.isfinite(reward), f"reward {reward}"
    assert isinstance(terminated, bool) and isinstance(truncated, bool)
    if info["diverged"]:
        assert terminated and reward == -env.unwrapped.divergence_penalty
    else:
        assert not terminated
    for key, value in info.items():
        a = np.asarray(value)
        if a.dtype.kind == "f":
            assert np.isfinite(a).all(), f"info[{key!r}] = {value}"


# ================================================================================= actions
float_dtypes = st.sampled_from([np.float16, np.float32, np.float64, np.longdouble])
_F64_MAX = float(np.finfo(np.float64).max)
int_dtypes = st.sampled_from([np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint32, np.uint64, np.bool_])


def finite_actions(n: int) -> st.SearchStrategy:
    """Anything numeric and finite of shape (n,): every float and integer dtype over its whole range
    (huge values, subnormals, −0.0), and Python lists of floats or ints."""
    return st.one_of(
        # (long doubles beyond the float64 range become inf, which is refused as non-finite)
        float_dtypes.flatmap(lambda dt: arrays(dt, n, elements=from_dtype(
            np.dtype(dt), allow_nan=False, allow_infinity=False,
            **({"min_value": -_F64_MAX, "max_value": _F64_MAX} if dt is np.longdouble else {})))),
        int_dtypes.flatmap(lambda dt: arrays(dt, n)),
        st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=n, max_size=n),
        # (Python ints beyond the float range raise ValueError: test_unconvertible_action_raises_value_error)
        st.lists(st.integers(-(2**64), 2**64), min_size=n, max_size=n),
    )


@env_ids
@wheel_models
@action_modes
@SETTINGS
@given(data=st.data())
def test_finite_action_is_clipped_to_the_box(env_id, wheel_model, action_mode, data):
    env = shared_env(env_id, wheel_model, action_mode)
    n = env.action_space.shape[0]
    action = data.draw(finite_actions(n), label="action")
    a64 = np.asarray(action, dtype=np.float64)
    clipped = np.clip(a64, -1.0, 1.0)
    event("beyond the box" if np.any(np.abs(a64) > 1) else "inside the box")

    env.reset(seed=0)
    out = env.step(action)
    assert_healthy_step(env, out)
    obs, reward, terminated, truncated, info = out
    assert not terminated, "one step of an in-box action from rest diverged"
    np.testing.assert_array_equal(info["clipped_action"], clipped)
    if np.any(np.abs(a64) > 1):
        assert info["action_clipped"] is True
    limit = env.unwrapped.plant.wheel_torque_limit
    assert np.all(np.abs(info["wheel_torques"]) <= limit * (1 + 1e-12))
    # exactly the step of the clipped action: clipping is all that happens to it
    env.reset(seed=0)
    obs2, reward2, *_ = env.step(clipped)
    assert obs.tobytes() == obs2.tobytes() and reward == reward2


def non_finite_actions(n: int) -> st.SearchStrategy:
    """Finite arrays with a non-empty set of entries replaced by NaN or ±inf (any float dtype)."""
    @st.composite
    def build(draw):
        dt = draw(st.sampled_from([np.float16, np.float32, np.float64]))
        a = draw(arrays(dt, n, elements=st.floats(-10, 10, width=16)))
        bad = draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=n, unique=True))
        for i in bad:
            a[i] = draw(st.sampled_from([NAN, INF, -INF]))
        as_list = draw(st.booleans())
        return (a.tolist() if as_list else a), sorted(bad)
    return build()


@env_ids
@action_modes
@SETTINGS
@given(data=st.data())
def test_non_finite_action_raises_naming_indices(env_id, action_mode, data):
    env = shared_env(env_id, "ideal", action_mode)
    n = env.action_space.shape[0]
    action, bad = data.draw(non_finite_actions(n), label="action, bad indices")
    env.reset(seed=0)
    before = sim_state(env)
    with pytest.raises(ValueError, match=re.escape(f"non-finite entries at indices {bad}")):
        env.step(action)
    assert sim_state(env) == before, "a rejected action changed the simulation"
    assert_healthy_step(env, env.step(np.zeros(n, np.float32)))  # and the env goes on


@env_ids
@action_modes
@SETTINGS
@given(data=st.data())
def test_wrong_shape_raises(env_id, action_mode, data):
    env = shared_env(env_id, "ideal", action_mode)
    n = env.action_space.shape[0]
    shape = data.draw(array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=n + 2).filter(lambda s: s != (n,)),
                      label="shape")
    fill = data.draw(st.sampled_from([0.0, 0.5, 3e4, NAN]), label="fill")
    action = np.full(shape, fill, dtype=data.draw(float_dtypes, label="dtype"))
    env.reset(seed=0)
    before = sim_state(env)
    with pytest.raises(ValueError, match=re.escape(f"expected {(n,)}")):
        env.step(action.tolist() if data.draw(st.booleans(), label="as list") else action)
    assert sim_state(env) == before


_NO_NUMBER = "abcdeghjklmopqrsuvwxyz _-"
"""Letters that never spell a float ("nan", "inf", "infinity" need n, i or f; digits are left out)."""


def non_numeric_actions(n: int) -> st.SearchStrategy:
    words = st.text(_NO_NUMBER, min_size=1, max_size=6).filter(lambda s: s.strip(" _-") != "e")
    return st.one_of(
        words,
        st.lists(words, min_size=n, max_size=n),
        st.lists(st.one_of(st.none(), st.floats(-1, 1)), min_size=n, max_size=n).filter(lambda v: None in v),
        st.dictionaries(words, st.floats(-1, 1), max_size=3),
        st.none(),
        st.binary(min_size=1, max_size=8),
        st.builds(object),
        st.lists(st.lists(st.floats(-1, 1), min_size=1, max_size=3), min_size=n, max_size=n),  # ragged / nested
    )


@env_ids
@action_modes
@SETTINGS
@given(data=st.data())
def test_non_numeric_action_raises_value_error(env_id, action_mode, data):
    env = shared_env(env_id, "ideal", action_mode)
    n = env.action_space.shape[0]
    action = data.draw(non_numeric_actions(n), label="action")
    env.reset(seed=0)
    before = sim_state(env)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    assert sim_state(env) == before


# ========================================================================== env kwargs
def numbers(low: float, high: float, specials: tuple = ()) -> st.SearchStrategy:
    """Floats in [low, high], about half the time, else a special (NaN, inf, a negative...) or a wrong type."""
    wrong_types = st.sampled_from([None, "1", [1.0], True])
    return st.one_of(st.floats(low, high), st.sampled_from((NAN, INF, -INF, -1.0, 0.0) + specials), wrong_types)


def vectors(size: int, low: float, high: float) -> st.SearchStrategy:
    """Tuples of ``size`` floats, sometimes of the wrong length or holding a non-finite entry."""
    return st.one_of(
        st.tuples(*[st.floats(low, high)] * size),
        st.lists(st.floats(low, high), min_size=0, max_size=size + 2).map(tuple),
        st.lists(st.one_of(st.floats(low, high), st.sampled_from([NAN, INF])), min_size=size, max_size=size).map(tuple),
        st.sampled_from([None, "abc", 1.0]),
    )


def ranges(low: float, high: float) -> st.SearchStrategy:
    """A mismatch value: a number or [low, high] (sometimes reversed, non-finite or malformed)."""
    return st.one_of(numbers(low, high), st.lists(numbers(low, high), min_size=0, max_size=3))


COMMON_KWARGS: dict[str, st.SearchStrategy] = {
    "wheel_model": st.sampled_from(["rollers", "ideal", "bogus", "", None]),
    "action_mode": st.sampled_from(["wrench", "wheel_torque", "bogus", None]),
    "frame_skip": st.one_of(st.integers(-2, 12), st.floats(0, 12), st.sampled_from([True, "5", None])),
    "physics_dt": numbers(1e-4, 0.05, (1e-3,)),
    "episode_duration": numbers(1e-3, 100.0),
    "reset_noise_scale": numbers(0.0, 1e3),
    "divergence_penalty": numbers(-1e3, 1e3),
    "position_weight": numbers(-10.0, 10.0),
    "orientation_weight": numbers(-10.0, 10.0),
    "effort_weight": numbers(-10.0, 10.0),
    "tracking_reward_start": numbers(0.0, 100.0),
    "render_mode": st.sampled_from([None, "rgb_array", "depth_array", "bogus"]),
    "payload_mass": ranges(0.0, 100.0),
    "payload_location": st.sampled_from(["base", "ee", "bogus", None, 3]),
    "payload_offset": vectors(3, -1.0, 1.0),
    "floor_friction": st.one_of(st.none(), ranges(0.0, 3.0)),
    "wheel_friction": ranges(0.0, 1.0),
    "wheel_viscous_friction": ranges(0.0, 1.0),
    "motor_strength": ranges(0.0, 3.0),
    "obs_noise_std": numbers(0.0, 100.0),
    "encoder_counts": st.one_of(st.integers(-5, 10**6), st.floats(1, 1000), st.sampled_from([None, True, "400"])),
    "action_delay": st.one_of(st.integers(-2, 50), st.lists(st.integers(-2, 50), max_size=3),
                              st.floats(0, 5), st.sampled_from([None, NAN, "1"])),
    "bogus_argument": st.just(1),
}
TASK_KWARGS: dict[str, dict[str, st.SearchStrategy]] = {
    BASE_ID: {
        "tracking_end": numbers(0.0, 100.0),
        "origin_tolerance": numbers(1e-6, 1.0),
        "arm_q": vectors(5, -3.0, 3.0),
    },
    WB_ID: {
        "regulation_end": numbers(0.0, 100.0),
        "setpoint": vectors(3, -10.0, 10.0),
        "setpoint_quat": vectors(4, -1.0, 1.0),
        "tracking_height": numbers(-1.0, 2.0),
        "tracking_quat": vectors(4, -1.0, 1.0),
    },
}


def run_episode_start(env: gym.Env, steps: int = 5, seed: int = 0) -> None:
    """reset and a few random in-box steps, each checked; stops at the end of the episode."""
    obs, info = env.reset(seed=seed)
    assert np.isfinite(obs).all() and env.observation_space.contains(obs), f"reset observation {obs}"
    assert env.metadata["render_fps"] > 0
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        out = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        assert_healthy_step(env, out)
        if out[2] or out[3]:
            event("episode ended" + (" by divergence" if out[4]["diverged"] else ""))
            break


@env_ids
@settings(SETTINGS, max_examples=60)
@given(data=st.data())
def test_env_kwargs_clear_error_or_healthy_env(env_id, data):
    pool = {**COMMON_KWARGS, **TASK_KWARGS.get(env_id, {})}
    names = data.draw(st.lists(st.sampled_from(sorted(pool)), max_size=3, unique=True), label="arguments")
    kwargs = {name: data.draw(pool[name], label=name) for name in names}
    kwargs.setdefault("wheel_model", "ideal")  # the cheap plant unless drawn
    try:
        env = env_class(env_id)(**kwargs)
    except (ValueError, TypeError) as err:
        event(f"rejected: {type(err).__name__}")
        assert str(err), "an error without a message"
        return
    event("accepted")
    try:
        run_episode_start(env)
    finally:
        env.close()


# ======================================================================= scenario files
def yaml_values() -> st.SearchStrategy:
    scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 1000), st.floats(-100, 100),
                        st.sampled_from([NAN, INF, -INF]), st.text(max_size=6))
    return st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                         st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                        max_leaves=6)


def mismatch_mappings() -> st.SearchStrategy:
    keys = st.one_of(st.sampled_from(MISMATCH_KEYS), st.sampled_from(MISMATCH_KEYS), st.text(max_size=8))
    return st.dictionaries(keys, yaml_values(), max_size=4)


def scenario_mappings() -> st.SearchStrategy:
    """Scenario files as mappings: mismatch keys (or not) with any YAML value, a description and overrides
    per env id (known, unknown or malformed). Keys are strings here; the text test below also writes keys of
    other and mixed types."""
    overrides = st.one_of(st.dictionaries(st.sampled_from(ENV_IDS + ["omni_gym/Nope-v0"]), mismatch_mappings(),
                                          max_size=2),
                          yaml_values())
    return st.builds(lambda base, extra: {**base, **extra}, mismatch_mappings(),
                     st.fixed_dictionaries({}, optional={"description": st.text(max_size=10), "overrides": overrides}))


def check_scenario_file(path: Path, env_id: str) -> None:
    """ConfigError naming the file, or env arguments that build an env which runs."""
    try:
        kwargs = load_scenario(path, env_id)
    except ConfigError as err:
        assert str(path) in str(err), f"the error does not name the file: {err}"
        event("ConfigError")
        return
    event("accepted")
    assert isinstance(kwargs, dict) and set(kwargs) <= set(MISMATCH_KEYS)
    env = env_class(env_id)(wheel_model="ideal", **kwargs)  # validated: must not raise
    try:
        run_episode_start(env, steps=3)
    finally:
        env.close()


@pytest.fixture(scope="module")
def scenario_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("scenarios")


@env_ids
@settings(SETTINGS, max_examples=60)
@given(data=st.data())
def test_scenario_mapping_config_error_or_healthy_env(scenario_dir, env_id, data):
    mapping = data.draw(scenario_mappings(), label="scenario")
    path = scenario_dir / "generated.yaml"
    path.write_text(yaml.safe_dump(mapping, allow_unicode=True), encoding="utf-8")
    check_scenario_file(path, env_id)


YAML_SNIPPETS = st.sampled_from([
    "1", "-1", "0.5", "1e400", "-.inf", ".nan", "[1, 2]", "[2, 1]", "[1, 2, 3]", "[]", "{a: 1}", "null", "~", "true",
    "'5'", "ee", "base", "!!binary AAAA", "!!python/object:os.system ls", "&a 1", "*a", "[", "}", "2001-01-01",
    "0x10", "1_000", "'", "|\n  text", "- 1\n- 2", "\t1",
])


@env_ids
@settings(SETTINGS, max_examples=60)
@given(data=st.data())
def test_scenario_text_config_error_or_healthy_env(scenario_dir, env_id, data):
    """Broken YAML: lines of ``key: value`` from known and unknown keys and odd YAML, or free text."""
    key = st.one_of(st.sampled_from(MISMATCH_KEYS + ("description", "overrides")), st.text(max_size=6))
    line = st.builds(lambda k, v, sep: f"{k}{sep}{v}", key, st.one_of(YAML_SNIPPETS, st.text(max_size=8)),
                     st.sampled_from([": ", ":", " : ", " "]))
    text = data.draw(st.one_of(st.lists(line, max_size=4).map("\n".join), st.text(max_size=40)), label="text")
    path = scenario_dir / "generated.yaml"
    path.write_text(text, encoding="utf-8")
    check_scenario_file(path, env_id)


# ============================================ regressions: the bugs these properties found (now fixed)
def test_scenario_not_utf8_raises_config_error(tmp_path):
    """load_yaml read with Path.read_text(): a file that is not UTF-8 raised UnicodeDecodeError."""
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"description: \xe9t\xe9\npayload_mass: 1\n")
    with pytest.raises(ConfigError, match=re.escape(str(path)) + ".*UTF-8"):
        load_scenario(path, BASE_ID)


@pytest.mark.parametrize("text", ["1: 2\na: 3\n", "overrides: {1: {}, a: {}}\n",
                                  "overrides: {omni_gym/YoubotBaseTracking-v0: {1: 2, a: 3}}\n"],
                         ids=["top", "overrides", "override-arguments"])
def test_scenario_with_mixed_key_types_raises_config_error(tmp_path, text):
    """load_scenario sorted the unknown keys: keys of mixed types raised TypeError ('<' not supported)."""
    path = tmp_path / "mixed.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(str(path)) + ".*must be strings"):
        load_scenario(path, BASE_ID)


@env_ids
def test_infinite_reset_noise_scale_is_rejected(env_id):
    """reset_noise_scale=inf passed the check (inf ≥ 0) and reset() raised OverflowError in uniform(-inf, inf)."""
    with pytest.raises(ValueError, match="reset_noise_scale"):
        env_class(env_id)(wheel_model="ideal", reset_noise_scale=INF)


@env_ids
@pytest.mark.parametrize("key", ["position_weight", "orientation_weight", "effort_weight", "divergence_penalty"])
@pytest.mark.parametrize("value", [NAN, INF, -INF, "1", True, None])
def test_non_finite_reward_weights_are_rejected(env_id, key, value):
    """The weights were not checked: NaN or inf gave NaN rewards (inf·0 in the effort of a zero action)."""
    with pytest.raises(ValueError, match=key):
        env_class(env_id)(wheel_model="ideal", **{key: value})


@env_ids
@pytest.mark.parametrize("key", ["position_weight", "orientation_weight", "effort_weight", "divergence_penalty"])
def test_negative_reward_weights_are_allowed(env_id, key):
    """Weights are any finite number (the documented semantics): a negative one is taken as given."""
    env = env_class(env_id)(wheel_model="ideal", **{key: -2.0})
    assert getattr(env, key) == -2.0


@pytest.mark.parametrize("env_id, kwargs", [
    (WB_ID, {"setpoint": (NAN, 0.0, 0.0)}),
    (WB_ID, {"setpoint": (1e5, 0.0, 0.0)}),  # beyond ±1000 m: the reference would leave the observation bound
    (WB_ID, {"setpoint": "abc"}),
    (WB_ID, {"setpoint_quat": (INF, 0.0, 0.0, 0.0)}),
    (WB_ID, {"setpoint_quat": (0.0, 0.0, 0.0, 0.0)}),
    (WB_ID, {"tracking_quat": (INF, 0.0, 0.0, 0.0)}),
    (WB_ID, {"tracking_quat": (1.0, 0.0, 0.0)}),
    (WB_ID, {"tracking_height": NAN}),
    (WB_ID, {"tracking_height": "1"}),
    (WB_ID, {"regulation_end": NAN}),
    (BASE_ID, {"arm_q": (NAN, 0.0, 0.0, 0.0, 0.0)}),
    (BASE_ID, {"arm_q": (0.0, 0.0)}),
    (BASE_ID, {"tracking_end": NAN}),
    (BASE_ID, {"tracking_end": "25"}),
    (BASE_ID, {"origin_tolerance": NAN}),
    (BASE_ID, {"origin_tolerance": INF}),
], ids=lambda v: "-".join(f"{k}={w}" for k, w in v.items()) if isinstance(v, dict) else v.removeprefix("omni_gym/"))
def test_non_finite_task_parameters_are_rejected(env_id, kwargs):
    """Non-finite task parameters were accepted: NaN observations at reset, a spurious divergence on every
    step, or (tracking_end, origin_tolerance, regulation_end NaN) stage switches silently disabled."""
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        env_class(env_id)(wheel_model="ideal", **kwargs)


def test_huge_quaternion_entries_are_normalised():
    """Finite but huge quaternion entries: normalised without overflow in the norm."""
    env = env_class(WB_ID)(wheel_model="ideal", setpoint_quat=(1e300, 0.0, 1e300, 0.0))
    np.testing.assert_allclose(env.task.setpoint_quat, [math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0])


@pytest.mark.parametrize("kwargs", [{"physics_dt": 0.5}, {"physics_dt": INF}, {"physics_dt": NAN},
                                    {"physics_dt": "0.002"}, {"physics_dt": True}, {"frame_skip": True},
                                    {"episode_duration": "30"}, {"episode_duration": NAN}],
                         ids=lambda kw: "-".join(f"{k}={v!r}" for k, v in kw.items()))
def test_bad_timing_arguments_raise_naming_them(kwargs):
    """physics_dt=inf was accepted; a string physics_dt or episode_duration gave "'>' not supported"; frame_skip
    True was taken as 1."""
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        env_class(BASE_ID)(wheel_model="ideal", **kwargs)


@pytest.mark.parametrize("frame_skip, fps", [(1000, 1), (333, 2), (5, 100), (1, 500)])
def test_render_fps_is_positive(frame_skip, fps):
    """render_fps = round(1/dt) was 0 once the control period passed 2 s (Gymnasium's checker needs > 0)."""
    env = env_class(BASE_ID)(wheel_model="ideal", frame_skip=frame_skip)
    assert env.metadata["render_fps"] == fps


@pytest.mark.parametrize("kind", ["huge_int", "complex", "complex_list", "numeric_strings", "numeric_string_mixed",
                                  "bytes_array"])
def test_unconvertible_action_raises_value_error(kind):
    """np.asarray's OverflowError (a Python int beyond the float range) escaped _check_action; complex actions
    were cast to their real part (ComplexWarning) and numeric strings ("0.5") were parsed."""
    env = shared_env(BASE_ID, "ideal", "wrench")
    env.reset(seed=0)
    action = {"huge_int": [10**400, 0, 0], "complex": np.array([0.5 + 1j, 0, 0]), "complex_list": [0.5, 1j, 0.0],
              "numeric_strings": ["0.5", "0", "0"], "numeric_string_mixed": [0.5, "0", 0.0],
              "bytes_array": np.array([b"0.5", b"0", b"0"])}[kind]
    before = sim_state(env)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    assert sim_state(env) == before


@pytest.mark.parametrize("value", [1001, 10**5, 10**9, [0, 10**9], 10**400])
def test_huge_action_delay_is_rejected(value):
    """action_delay had no upper bound and reset() allocated one array per delayed step: 10**9 needed ~100 GB."""
    with pytest.raises(ValueError, match="action_delay"):
        env_class(BASE_ID)(wheel_model="ideal", action_delay=value)


def test_largest_action_delay_is_cheap():
    env = env_class(BASE_ID)(wheel_model="ideal", action_delay=MAX_ACTION_DELAY)
    tracemalloc.start()
    try:
        env.reset(seed=0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1e6, f"reset allocated {peak / 1e6:.1f} MB for the delay buffer"
    assert_healthy_step(env, env.step(np.zeros(env.action_space.shape, np.float32)))


@pytest.mark.parametrize("kwargs", [{"obs_noise_std": 1e5}, {"obs_noise_std": 1.5}, {"reset_noise_scale": 1e6},
                                    {"reset_noise_scale": 1.5}],
                         ids=lambda kw: "-".join(f"{k}={v}" for k, v in kw.items()))
def test_large_noise_is_rejected(kwargs):
    """reset() never checked its observation against OBS_BOUND: a huge obs_noise_std or reset_noise_scale gave a
    reset observation outside observation_space (and every step then reported diverged=True)."""
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        env_class(BASE_ID)(wheel_model="ideal", **kwargs)


@env_ids
@pytest.mark.parametrize("kwargs", [{"obs_noise_std": MAX_OBS_NOISE_STD},
                                    {"reset_noise_scale": MAX_RESET_NOISE_SCALE},
                                    {"obs_noise_std": MAX_OBS_NOISE_STD, "reset_noise_scale": MAX_RESET_NOISE_SCALE}],
                         ids=lambda kw: "-".join(kw))
def test_largest_noise_keeps_reset_observation_in_space(env_id, kwargs):
    env = env_class(env_id)(wheel_model="ideal", **kwargs)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        assert env.observation_space.contains(obs), f"max |obs| = {np.abs(obs).max():.3g}"


class _Timeout(Exception):
    pass


@pytest.mark.parametrize("physics_dt", [1e-300, 1e-6, 0.0101])
def test_physics_dt_out_of_range_is_rejected_quickly(physics_dt):
    """physics_dt had no lower bound and the rollers plant settles for 0.2 s of simulated time at construction:
    1e-300 looped forever in YoubotPlant._settle (round(0.2/1e-300) mj_steps)."""
    def on_alarm(signum, frame):
        raise _Timeout
    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, 3.0)
    try:
        with pytest.raises(ValueError, match="physics_dt"):
            env_class(BASE_ID)(wheel_model="rollers", physics_dt=physics_dt)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize("physics_dt", PHYSICS_DT_RANGE)
def test_physics_dt_range_ends_are_accepted(physics_dt):
    env = env_class(BASE_ID)(wheel_model="ideal", physics_dt=physics_dt)
    assert env.model.opt.timestep == physics_dt
    run_episode_start(env, steps=2)


@env_ids
@pytest.mark.parametrize("wheel_model", ["ideal", "rollers"])
def test_driving_far_is_the_edge_of_the_world_not_a_divergence(env_id, wheel_model):
    """A healthy robot far from the origin was flagged diverged once its world-frame observation passed
    OBS_BOUND (10 km), with the divergence penalty. Now the episode is truncated once the base leaves
    ±WORLD_HALF_WIDTH: no penalty, and the observation stays in the observation space."""
    import mujoco

    from omni_gym.envs.core import WORLD_HALF_WIDTH

    env = gym.make(env_id, wheel_model=wheel_model, episode_duration=float("inf"))
    env.reset(seed=0)
    u = env.unwrapped
    zero = np.zeros(env.action_space.shape, np.float32)
    d = u.data
    d.qpos[u.plant.base_qpos] = WORLD_HALF_WIDTH - 1.0  # near the edge: an ordinary step
    mujoco.mj_forward(u.model, d)
    obs, reward, terminated, truncated, info = env.step(zero)
    assert not (terminated or truncated or info["diverged"])
    d.qpos[u.plant.base_qpos] = WORLD_HALF_WIDTH + 1.0
    mujoco.mj_forward(u.model, d)
    obs, reward, terminated, truncated, info = env.step(zero)
    assert truncated and not terminated and not info["diverged"] and info["reward_divergence"] == 0.0
    assert env.observation_space.contains(obs) and np.isfinite(reward)
