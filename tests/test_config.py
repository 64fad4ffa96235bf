"""YAML configuration: scenarios (omni_gym/scenarios) and training runs (configs/*.yaml).

Every shipped file must load and validate, and every kind of mistake must raise ConfigError naming
the file and the key. Runs in about a second.
"""

from __future__ import annotations

import copy
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import omni_gym
from baselines.config import CONFIG_DIR, TrainConfig, load_train_config
from omni_gym.config import SCENARIO_DIR, ConfigError, load_scenario, load_yaml, scenario_names
from omni_gym.envs.mismatch import MISMATCH_KEYS, Mismatch, Range

pytestmark = pytest.mark.filterwarnings("error")

BASE_ID = "omni_gym/YoubotBaseTracking-v0"
WB_ID = "omni_gym/YoubotWholeBodyTracking-v0"
SCENARIO_FILES = sorted(SCENARIO_DIR.glob("*.yaml"))
EXPERIMENT_DIR = CONFIG_DIR.parent / "docs" / "experiments" / "configs"
TRAIN_FILES = sorted([*CONFIG_DIR.glob("*.yaml"), *EXPERIMENT_DIR.glob("*.yaml")])




def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ================================================================================ scenarios
def test_shipped_scenarios_found():
    assert {"nominal", "payload", "friction", "delay_noise", "all"} <= set(scenario_names())
    assert len(SCENARIO_FILES) == len(scenario_names())


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_load_every_scenario_for_every_env(path, env_id):
    kw = load_scenario(path.stem, env_id)
    assert isinstance(kw, dict) and set(kw) <= set(MISMATCH_KEYS)
    assert load_scenario(path, env_id) == kw  # by path too
    # and the env accepts it: an episode starts and steps
    env = gym.make(env_id, wheel_model="ideal", **kw)
    _, info = env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape, np.float32))
    env.close()
    if path.stem == "nominal":
        assert kw == {}
        assert not env.unwrapped.mismatch.active


def test_payload_scenario_overrides():
    base = load_scenario("payload", BASE_ID)
    wb = load_scenario("payload", WB_ID)
    assert base["payload_location"] == "base" and base["payload_mass"] == [5.0, 15.0]
    assert wb["payload_location"] == "ee" and wb["payload_mass"] == [0.3, 1.0]
    assert wb["payload_offset"] == [0.0, 0.0, 0.0]
    # the common entries stay for the other env (all.yaml: everything plus the override)
    wb_all = load_scenario("all", WB_ID)
    assert wb_all["payload_location"] == "ee" and wb_all["encoder_counts"] == 400


@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_randomized_scenario_covers_every_evaluation_scenario(env_id):
    """``randomized`` (for training) draws its mismatches from ranges holding each evaluation scenario's
    values and the nominal robot's. Sensing is not covered: it is fixed, always on (as in delay_noise
    and all)."""
    from omni_gym.robot.params import DEFAULT_PARAMS

    nominal_floor = Range(DEFAULT_PARAMS.contact.friction, DEFAULT_PARAMS.contact.friction)
    rand = Mismatch.from_kwargs(load_scenario("randomized", env_id), has_arm="WholeBody" in env_id)
    evaluation = set(scenario_names()) - {"randomized"}
    assert {"nominal", "payload", "friction", "delay_noise", "all"} <= evaluation
    for name in sorted(evaluation):
        mm = Mismatch.from_kwargs(load_scenario(name, env_id), has_arm="WholeBody" in env_id)
        for key in ("payload_mass", "floor_friction", "wheel_friction", "wheel_viscous_friction", "motor_strength"):
            r, v = getattr(rand, key), getattr(mm, key)
            if key == "floor_friction":  # None: the nominal one
                r, v = r or nominal_floor, v or nominal_floor
            assert r.low <= v.low and v.high <= r.high, (name, key, r, v)
        assert rand.action_delay[0] <= mm.action_delay[0] and mm.action_delay[1] <= rand.action_delay[1], name
        if mm.payload_mass.high > 0:
            assert (rand.payload_location, rand.payload_offset) == (mm.payload_location, mm.payload_offset), name
    assert rand.obs_noise_std == 0.002 and rand.encoder_counts == 400


def test_load_scenario_returns_fresh_dicts():
    a = load_scenario("all", BASE_ID)
    a["payload_mass"] = 99
    assert load_scenario("all", BASE_ID)["payload_mass"] != 99


def test_unknown_scenario_lists_known():
    with pytest.raises(ConfigError, match="unknown scenario 'payloads'") as err:
        load_scenario("payloads", BASE_ID)
    for name in scenario_names():
        assert name in str(err.value)


def test_scenario_unknown_env_id():
    with pytest.raises(ConfigError, match="YoubotBase-v9"):
        load_scenario("nominal", "omni_gym/YoubotBase-v9")


def test_scenario_broken_yaml_names_file(tmp_path):
    p = write(tmp_path, "broken.yaml", "payload_mass: [1.0, 2.0\nfloor_friction: 0.5\n")
    with pytest.raises(ConfigError, match="broken.yaml.*not valid YAML"):
        load_scenario(p, BASE_ID)


def test_scenario_not_a_mapping(tmp_path):
    p = write(tmp_path, "list.yaml", "- payload_mass\n- 1.0\n")
    with pytest.raises(ConfigError, match="list.yaml.*mapping"):
        load_scenario(p, BASE_ID)


def test_scenario_empty_file_is_nominal(tmp_path):
    assert load_scenario(write(tmp_path, "empty.yml", ""), BASE_ID) == {}


def test_scenario_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found.*nope.yaml"):
        load_scenario(tmp_path / "nope.yaml", BASE_ID)


def test_scenario_unknown_key_named(tmp_path):
    p = write(tmp_path, "typo.yaml", "payload_mas: 5.0\n")
    with pytest.raises(ConfigError, match=r"typo.yaml.*payload_mas\b") as err:
        load_scenario(p, BASE_ID)
    assert "payload_mass" in str(err.value)  # the valid keys are listed


@pytest.mark.parametrize("text, key", [
    ("payload_mass: -1.0\n", "payload_mass"),
    ("payload_mass: [15.0, 5.0]\n", "payload_mass"),
    ("floor_friction: .nan\n", "floor_friction"),
    ("action_delay: 1.5\n", "action_delay"),
    ("encoder_counts: -400\n", "encoder_counts"),
    ("payload_location: roof\n", "payload_location"),
    ("obs_noise_std: lots\n", "obs_noise_std"),
])
def test_scenario_bad_value(tmp_path, text, key):
    p = write(tmp_path, "bad.yaml", text)
    with pytest.raises(ConfigError, match=f"bad.yaml.*{key}"):
        load_scenario(p, BASE_ID)


def test_scenario_ee_payload_needs_an_override_on_the_base_env(tmp_path):
    p = write(tmp_path, "ee.yaml", "payload_mass: 0.5\npayload_location: ee\n")
    assert load_scenario(p, WB_ID)["payload_location"] == "ee"
    with pytest.raises(ConfigError, match="payload_location"):
        load_scenario(p, BASE_ID)


def test_scenario_overrides_for_unknown_env_id(tmp_path):
    p = write(tmp_path, "ov.yaml", "payload_mass: 1.0\noverrides:\n  omni_gym/YoubotArm-v0:\n    payload_mass: 2.0\n")
    with pytest.raises(ConfigError, match="ov.yaml.*omni_gym/YoubotArm-v0"):
        load_scenario(p, BASE_ID)


def test_scenario_overrides_validated_for_the_other_env_too(tmp_path):
    p = write(tmp_path, "ov.yaml", f"overrides:\n  {WB_ID}:\n    payload_mass: -2.0\n")
    with pytest.raises(ConfigError, match="ov.yaml.*payload_mass"):
        load_scenario(p, BASE_ID)


@pytest.mark.parametrize("text", ["overrides: [1, 2]\n", f"overrides:\n  {WB_ID}: 3\n"])
def test_scenario_overrides_must_be_mappings(tmp_path, text):
    with pytest.raises(ConfigError, match="ov.yaml.*overrides"):
        load_scenario(write(tmp_path, "ov.yaml", text), BASE_ID)


# =========================================================================== training configs
@pytest.mark.parametrize("path", TRAIN_FILES, ids=lambda p: p.stem)
def test_every_train_config_validates(path):
    cfg = load_train_config(path)
    assert cfg.env_id in omni_gym.ENV_IDS and cfg.algo in ("sac", "td3", "ppo")
    assert cfg.n_timesteps > 0
    # the round trip through to_dict (what baselines.train writes as config.yaml) validates again
    again = TrainConfig.from_dict(yaml.safe_load(yaml.safe_dump(cfg.to_dict())), source="roundtrip")
    assert again == cfg


def test_shipped_train_configs_cover_all_algos():
    assert {load_train_config(p).algo for p in TRAIN_FILES} == {"sac", "td3", "ppo"}


def test_overrides_replace_top_level_keys():
    cfg = load_train_config(CONFIG_DIR / "base_residual_sac.yaml", {"n_timesteps": 123, "seed": 4})
    assert (cfg.n_timesteps, cfg.seed) == (123, 4)
    with pytest.raises(ConfigError, match="n_timesteps"):
        load_train_config(CONFIG_DIR / "base_residual_sac.yaml", {"n_timesteps": -1})


@pytest.fixture
def sac_dict():
    return yaml.safe_load((CONFIG_DIR / "base_residual_sac.yaml").read_text())


def dump(tmp_path: Path, data: dict, name: str = "train.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def test_train_unknown_top_level_key(tmp_path, sac_dict):
    sac_dict["n_timestep"] = 100
    with pytest.raises(ConfigError, match=r"train.yaml.*n_timestep\b") as err:
        load_train_config(dump(tmp_path, sac_dict))
    assert "n_timesteps" in str(err.value)  # valid keys listed


def test_train_missing_env_id(tmp_path, sac_dict):
    del sac_dict["env_id"]
    with pytest.raises(ConfigError, match="train.yaml.*env_id"):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_unknown_env_id(tmp_path, sac_dict):
    sac_dict["env_id"] = "omni_gym/Youbot-v1"
    with pytest.raises(ConfigError, match="train.yaml.*env_id.*Youbot-v1"):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_bad_algo(tmp_path, sac_dict):
    sac_dict["algo"] = "ddpg"
    with pytest.raises(ConfigError, match="train.yaml.*algo.*ddpg"):
        load_train_config(dump(tmp_path, sac_dict))


@pytest.mark.parametrize("key, value", [
    ("n_timesteps", "100k"), ("n_timesteps", 1.5e5 + 0.5), ("n_timesteps", True), ("n_timesteps", -5),
    ("n_envs", 0), ("n_envs", "2"), ("seed", 0.5), ("eval_freq", None), ("eval_episodes", "one"),
    ("checkpoint_freq", [1]),
])
def test_train_bad_integers(tmp_path, sac_dict, key, value):
    sac_dict[key] = value
    with pytest.raises(ConfigError, match=f"train.yaml.*{key}"):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_yaml_1e5_is_a_number(tmp_path, sac_dict):
    """PyYAML alone reads 1e5 and 3e-4 (no dot) as strings; RL Zoo's configs write them so. Here they are
    numbers, and an integer key takes 1e5 as 100000."""
    sac_dict["n_timesteps"], sac_dict["hyperparams"]["learning_rate"] = 100_000, 0.0003
    text = yaml.safe_dump(sac_dict).replace("n_timesteps: 100000", "n_timesteps: 1e5")
    text = text.replace("learning_rate: 0.0003", "learning_rate: 3e-4")
    assert "1e5" in text and "3e-4" in text
    cfg = load_train_config(write(tmp_path, "t.yaml", text))
    assert cfg.n_timesteps == 100_000 and cfg.hyperparams["learning_rate"] == 3e-4


@pytest.mark.parametrize("key", ["policy_kwargs", "hyperparams", "env_kwargs", "wrapper_kwargs"])
def test_train_mappings(tmp_path, sac_dict, key):
    sac_dict[key] = [1, 2]
    with pytest.raises(ConfigError, match=f"train.yaml.*{key}"):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_unknown_wrapper_kwargs_key(tmp_path, sac_dict):
    sac_dict["wrapper_kwargs"] = {"alpha": 0.2, "append_baseline": True}
    with pytest.raises(ConfigError, match=r"train.yaml.*append_baseline\b"):
        load_train_config(dump(tmp_path, sac_dict))


@pytest.mark.parametrize("value", [0, -0.1, "small"])
def test_train_bad_initial_std(tmp_path, sac_dict, value):
    sac_dict["initial_std"] = value
    with pytest.raises(ConfigError, match="train.yaml.*initial_std"):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_unknown_scenario(tmp_path, sac_dict):
    sac_dict["scenario"] = "paylod"
    with pytest.raises(ConfigError, match="paylod.*known: .*payload"):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found.*missing.yaml"):
        load_train_config(tmp_path / "missing.yaml")


def test_train_broken_yaml(tmp_path):
    p = write(tmp_path, "broken.yaml", "env_id: omni_gym/YoubotBaseTracking-v0\nhyperparams: {batch_size: 3\n")
    with pytest.raises(ConfigError, match="broken.yaml"):
        load_train_config(p)


def test_load_yaml_top_level_must_be_mapping(tmp_path):
    with pytest.raises(ConfigError, match="x.yaml.*mapping.*list"):
        load_yaml(write(tmp_path, "x.yaml", "[1, 2]\n"))


# --------------------------------------------------------------- validation of nested values
def test_train_unknown_scenario_names_the_file(tmp_path, sac_dict):
    sac_dict["scenario"] = "paylod"
    with pytest.raises(ConfigError) as err:
        load_train_config(dump(tmp_path, sac_dict))
    assert "train.yaml" in str(err.value)


@pytest.mark.parametrize("alpha", [-0.2, "big"])
def test_train_bad_alpha_value(tmp_path, sac_dict, alpha):
    sac_dict["wrapper_kwargs"] = {"alpha": alpha}
    with pytest.raises(ConfigError, match="alpha"):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_env_kwargs_clash_with_scenario(tmp_path, sac_dict):
    sac_dict["env_kwargs"] = {**sac_dict["env_kwargs"], "action_delay": 1}  # scenario "all" sets it too
    with pytest.raises(ConfigError, match="action_delay"):
        load_train_config(dump(tmp_path, sac_dict))


@pytest.mark.parametrize("key, value", [("env_kwargs", {"wheel_modle": "ideal"}),
                                        ("hyperparams", {"learning_rat": 0.001})])
def test_train_unknown_nested_keys(tmp_path, sac_dict, key, value):
    sac_dict[key] = value
    with pytest.raises(ConfigError, match=next(iter(value))):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_bool_fields(tmp_path, sac_dict):
    sac_dict["residual"] = "false"
    with pytest.raises(ConfigError, match="residual"):
        load_train_config(dump(tmp_path, sac_dict))


def test_train_config_dict_is_not_shared(sac_dict):
    a = TrainConfig.from_dict(copy.deepcopy(sac_dict))
    b = TrainConfig.from_dict(copy.deepcopy(sac_dict))
    a.hyperparams["batch_size"] = 1
    assert b.hyperparams["batch_size"] == 256


# ------------------------------------------------------------------------------ imitation stage
@pytest.fixture
def imitation_dict():
    return yaml.safe_load((CONFIG_DIR / "wholebody_residual_ppo_imitation.yaml").read_text())


def test_imitation_settings_take_the_defaults(tmp_path, imitation_dict):
    from baselines.config import IMITATION_DEFAULTS

    imitation_dict["imitation"] = {"iterations": 2}
    cfg = load_train_config(dump(tmp_path, imitation_dict))
    assert cfg.imitation_settings() == {**IMITATION_DEFAULTS, "iterations": 2}
    del imitation_dict["imitation"]
    assert load_train_config(dump(tmp_path, imitation_dict)).imitation_settings() is None


@pytest.mark.parametrize("change, match", [
    ({"imitation": [1, 2]}, r"imitation: Input should be a valid dictionary"),
    ({"imitation": {"rounds": 3}}, r"unknown key 'imitation.rounds' in imitation; valid: iterations"),
    ({"imitation": {"steps": 0}}, r"imitation.steps: Input should be greater than or equal to 1 \(got 0\)"),
    ({"imitation": {"epochs": 2.5}}, r"imitation.epochs: Input should be a valid integer \(got 2.5\)"),
    ({"imitation": {"learning_rate": -1}}, r"imitation.learning_rate: Input should be greater than 0"),
    ({"imitation": {"value_warmup": "yes"}}, r"imitation.value_warmup: Input should be a valid boolean"),
    ({"residual": False}, r"imitation is for PPO residual runs"),
    ({"wrapper_kwargs": {"alpha": 1.0}}, r"imitation needs wrapper_kwargs.expert"),
    ({"wrapper_kwargs": {"expert": "anticipate"}}, r"wrapper_kwargs.expert: Input should be a valid dictionary"),
    ({"wrapper_kwargs": {"expert": {"anticipate": True, "kp_positon": 3.0}}}, r"wrapper_kwargs: expert .*kp_positon"),
    ({"env_kwargs": {"wheel_model": "ideal"}, "wrapper_kwargs": {"alpha": 1.0, "expert": {"anticipate": True}}},
     r"wrapper_kwargs: .*anticipate=True needs the env's reference_preview"),
])
def test_imitation_config_errors(tmp_path, imitation_dict, change, match):
    imitation_dict.update(change)
    with pytest.raises(ConfigError, match=match):
        load_train_config(dump(tmp_path, imitation_dict))


# ------------------------------------------ every value checked by type and range (issue 18)
def _set(data: dict, dotted: str, value) -> dict:
    *path, last = dotted.split(".")
    node = data
    for p in path:
        node = node.setdefault(p, {})
    node[last] = value
    return data


@pytest.mark.parametrize("dotted, value, match", [
    # each of these reached SB3 or torch (a raw traceback after the run folder was written), or was
    # accepted silently
    ("policy", "CnnPolicy", r"policy: Input should be 'MlpPolicy'"),
    ("policy", 3, r"policy: Input should be 'MlpPolicy'"),
    ("hyperparams.learning_rate", "abc", r"hyperparams.learning_rate: Input should be a valid number"),
    ("hyperparams.learning_rate", 0, r"hyperparams.learning_rate: Input should be greater than 0"),
    ("hyperparams.learning_rate", float("nan"), r"hyperparams.learning_rate: Input should be a finite number"),
    ("hyperparams.batch_size", 0, r"hyperparams.batch_size: Input should be greater than or equal to 1"),
    ("hyperparams.batch_size", 32.5, r"hyperparams.batch_size: Input should be a valid integer"),
    ("hyperparams.buffer_size", -1, r"hyperparams.buffer_size"),
    ("hyperparams.gamma", 2, r"hyperparams.gamma: Input should be less than or equal to 1"),
    ("hyperparams.gamma", 0, r"hyperparams.gamma: Input should be greater than 0"),
    ("hyperparams.tau", 1.5, r"hyperparams.tau"),
    ("hyperparams.ent_coef", "sometimes", r"hyperparams.ent_coef"),
    ("hyperparams.ent_coef", -0.1, r"hyperparams.ent_coef"),
    ("hyperparams.train_freq", [1, "epoch"], r"hyperparams.train_freq"),
    ("hyperparams.gradient_steps", 0, r"hyperparams.gradient_steps: 0 gradient steps would never learn"),
    ("hyperparams.n_epochs", 10, r"unknown key 'hyperparams.n_epochs' in hyperparams \(SAC\); valid: learning_rate"),
    ("policy_kwargs.net_arch", [64, 0], r"policy_kwargs.net_arch"),
    ("policy_kwargs.net_arch", "big", r"policy_kwargs.net_arch"),
    ("policy_kwargs.activation_fn", "torch.nn.Tanh", r"policy_kwargs.activation_fn"),
    ("policy_kwargs.log_std_init", float("inf"), r"policy_kwargs.log_std_init: Input should be a finite number"),
    ("policy_kwargs.ortho_init", True, r"unknown key 'policy_kwargs.ortho_init' in policy_kwargs \(SAC\)"),
    ("initial_std", float("inf"), r"initial_std: Input should be a finite number"),
    ("wrapper_kwargs.alpha", float("inf"), r"wrapper_kwargs.alpha: Input should be a finite number"),
    ("wrapper_kwargs.residual_penalty", -1, r"wrapper_kwargs.residual_penalty"),
    ("wrapper_kwargs.observation_keys", "errors", r"wrapper_kwargs.observation_keys: Input should be a valid list"),
    ("wrapper_kwargs.observation_keys", [], r"wrapper_kwargs.observation_keys"),
    ("wrapper_kwargs.observation_keys", ["error"], r"wrapper_kwargs: unknown observation_keys \['error'\]"),
    ("wrapper_kwargs.observation_keys", ["base_twist", "base_twist"], r"names a key twice: \['base_twist'\]"),
    ("eval_episodes", 0, r"eval_episodes: Input should be greater than or equal to 1"),
    ("scenario", 3, r"scenario: Input should be a valid string"),
    ("init_from", "", r"init_from"),
    ("run_id", 5, r"run_id"),
])
def test_train_every_value_is_checked(tmp_path, sac_dict, dotted, value, match):
    with pytest.raises(ConfigError, match=r"train.yaml: .*" + match):
        load_train_config(dump(tmp_path, _set(sac_dict, dotted, value)))


@pytest.mark.parametrize("dotted, value, match", [
    ("hyperparams.n_steps", 1, r"hyperparams.n_steps: Input should be greater than or equal to 2"),
    ("hyperparams.batch_size", 1, r"hyperparams.batch_size: Input should be greater than or equal to 2"),
    ("hyperparams.gae_lambda", 1.2, r"hyperparams.gae_lambda"),
    ("hyperparams.clip_range", 0, r"hyperparams.clip_range"),
    ("hyperparams.target_kl", -0.01, r"hyperparams.target_kl"),
    ("hyperparams.buffer_size", 1000, r"unknown key 'hyperparams.buffer_size' in hyperparams \(PPO\)"),
    ("policy_kwargs.net_arch", {"pi": [64], "qf": [64]}, r"policy_kwargs.net_arch"),
])
def test_train_ppo_values_are_checked(tmp_path, dotted, value, match):
    data = yaml.safe_load((CONFIG_DIR / "base_residual_ppo.yaml").read_text())
    with pytest.raises(ConfigError, match=r"train.yaml: .*" + match):
        load_train_config(dump(tmp_path, _set(data, dotted, value)))


def test_train_values_that_are_fine(tmp_path, sac_dict):
    """The checks are not stricter than SB3: its own forms of these values pass."""
    for dotted, value in [("hyperparams.train_freq", [4, "episode"]), ("hyperparams.ent_coef", "auto_0.1"),
                          ("hyperparams.ent_coef", 0.2), ("hyperparams.gradient_steps", -1),
                          ("policy_kwargs.activation_fn", "relu"), ("policy_kwargs.net_arch", {"pi": [8], "qf": [8]}),
                          ("hyperparams.learning_rate", 1)]:
        cfg = load_train_config(dump(tmp_path, _set(copy.deepcopy(sac_dict), dotted, value)))
        assert cfg is not None
    import torch

    cfg = load_train_config(dump(tmp_path, _set(copy.deepcopy(sac_dict), "policy_kwargs.activation_fn", "relu")))
    assert cfg.sb3_policy_kwargs()["activation_fn"] is torch.nn.ReLU
    assert cfg.policy_kwargs["activation_fn"] == "relu"  # config.yaml keeps the name


def test_duplicate_yaml_keys_are_refused(tmp_path):
    text = (CONFIG_DIR / "base_residual_sac.yaml").read_text()
    p = write(tmp_path, "dup.yaml", text + "\nseed: 3\n" if "\nseed:" in text else text + "\nalgo: ppo\n")
    with pytest.raises(ConfigError, match=r"dup.yaml: not valid YAML: .*key '(seed|algo)' given twice"):
        load_train_config(p)
    nested = write(tmp_path, "dup2.yaml", "env_id: omni_gym/YoubotBaseTracking-v0\nhyperparams:\n"
                   "  gamma: 0.9\n  batch_size: 64\n  gamma: 0.99\n")
    with pytest.raises(ConfigError, match=r"key 'gamma' given twice \(first at line 3\)"):
        load_train_config(nested)
    # scenario files too
    with pytest.raises(ConfigError, match="given twice"):
        load_scenario(write(tmp_path, "s.yaml", "floor_friction: 0.5\nfloor_friction: 0.7\n"), BASE_ID)


# ------------------------------------------------------------------ scenario= in the envs (issue 19)
@pytest.mark.parametrize("env_id", omni_gym.ENV_IDS)
def test_envs_take_a_scenario_by_name_or_path(env_id, tmp_path):
    by_name = gym.make(env_id, wheel_model="ideal", scenario="all")
    by_kwargs = gym.make(env_id, wheel_model="ideal", **load_scenario("all", env_id))
    by_path = gym.make(env_id, wheel_model="ideal", scenario=SCENARIO_DIR / "all.yaml")
    obs = [e.reset(seed=3)[0] for e in (by_name, by_kwargs, by_path)]
    np.testing.assert_array_equal(obs[0], obs[1])
    np.testing.assert_array_equal(obs[0], obs[2])
    assert by_name.unwrapped.mismatch == by_kwargs.unwrapped.mismatch
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", wheel_model="ideal",
                        scenario="all")
    np.testing.assert_array_equal(venv.reset(seed=3)[0][0], obs[0])
    venv.close()
    with pytest.raises(ValueError, match=r"unknown scenario 'paylod'; known: .*payload"):
        gym.make(env_id, scenario="paylod")
    with pytest.raises(ValueError, match=r"\['action_delay'\] are set by scenario 'all' too"):
        gym.make(env_id, scenario="all", action_delay=0)
    with pytest.raises(TypeError, match="scenario must be a scenario name or a path"):
        gym.make(env_id, scenario=3)
    with pytest.raises(ValueError, match="not found"):
        gym.make(env_id, scenario=tmp_path / "missing.yaml")
