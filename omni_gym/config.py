"""YAML configuration: mismatch scenarios, validated eagerly.

The shipped scenarios are package data, ``omni_gym/scenarios/<name>.yaml``; both envs take one by name or
path (``scenario=``). A scenario file holds mismatch arguments only (see :mod:`omni_gym.envs.mismatch`).
Unknown keys, wrong types, a key given twice and missing files raise
:class:`ConfigError`, which names the file and the key. (Training configs are the training scripts'
business: ``baselines.config``.)
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from omni_gym.envs.mismatch import MISMATCH_KEYS, Mismatch

__all__ = ["ConfigError", "SCENARIO_DIR", "load_yaml", "load_scenario", "scenario_names"]

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
"""The shipped scenarios (package data)."""


class ConfigError(ValueError):
    """A configuration file is missing, unreadable or invalid."""


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, with two changes: a key given twice in one mapping is an error (PyYAML keeps
    the last one silently), and ``1e-3`` is a number (YAML 1.1 wants ``1.0e-3``; YAML 1.2 and every
    config a user copies from RL Zoo write ``1e-3``)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                twice = key in seen
            except TypeError:  # an unhashable key: construct_mapping reports it
                break
            if twice:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} given twice (first at line {seen[key].start_mark.line + 1})",
                    key_node.start_mark)
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def parse_yaml_value(text: str) -> Any:
    """One value written as in a config file (``1e-3`` a number, ``true`` a bool, ``[64, 64]`` a list), by
    the same loader; ConfigError if it is not valid YAML."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as err:
        raise ConfigError(f"{text!r}: not a valid value: {err}") from None


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a UTF-8 YAML mapping with string keys, each key once, with errors that name the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a byte-order mark is fine
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start}: {err.object[err.start:err.end]!r}); "
                          "save the file as UTF-8") from None
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    _check_keys(data, path, "the top level")
    return data


def _check_keys(mapping: dict[Any, Any], path: Path, where: str) -> None:
    """Keys of a config mapping are strings: ``1: 2`` or ``true: x`` is a mistake, and names must sort."""
    bad = [k for k in mapping if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"{path}: keys at {where} must be strings; got {bad[0]!r} ({type(bad[0]).__name__})")


def scenario_names(scenario_dir: Path = SCENARIO_DIR) -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in scenario_dir.glob("*.yaml"))


def load_scenario(name_or_path: str | Path, env_id: str, scenario_dir: Path = SCENARIO_DIR) -> dict[str, Any]:
    """Env keyword arguments of a scenario for ``env_id``: a shipped name (:func:`scenario_names`) or a path
    to a YAML file.

    A scenario file holds mismatch arguments, an optional ``description`` and an optional
    ``overrides`` mapping from env id to arguments that replace the common ones for that env.
    """
    import omni_gym

    if env_id not in omni_gym.ENV_IDS:
        raise ConfigError(f"unknown env_id {env_id!r}; valid: {', '.join(omni_gym.ENV_IDS)}")
    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        p = scenario_dir / f"{name_or_path}.yaml"
        if not p.is_file():
            known = ", ".join(scenario_names(scenario_dir))
            raise ConfigError(f"unknown scenario {str(name_or_path)!r}; known: {known} (or a path to a .yaml file)")
    data = load_yaml(p)
    unknown = sorted(set(data) - set(MISMATCH_KEYS) - {"description", "overrides"})
    if unknown:
        raise ConfigError(f"{p}: unknown scenario key(s) {unknown}; valid: {', '.join(MISMATCH_KEYS)}, "
                          "description, overrides")
    data.pop("description", None)
    overrides = data.pop("overrides", None) or {}
    if not isinstance(overrides, dict):
        raise ConfigError(f"{p}: overrides must map env ids to arguments")
    _check_keys(overrides, p, "overrides")
    bad_ids = sorted(set(overrides) - set(omni_gym.ENV_IDS))
    if bad_ids:
        raise ConfigError(f"{p}: overrides for unknown env id(s) {bad_ids}")
    for eid, extra in overrides.items():
        if not isinstance(extra, dict):
            raise ConfigError(f"{p}: overrides[{eid!r}] must be a mapping")
        _check_keys(extra, p, f"overrides[{eid!r}]")
        merged = {**data, **extra}
        try:
            Mismatch.from_kwargs(merged, has_arm="WholeBody" in eid)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{p} (for {eid}): {err}") from None
    data.update(overrides.get(env_id, {}))
    try:
        Mismatch.from_kwargs(data, has_arm="WholeBody" in env_id)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{p}: {err}") from None
    return data
