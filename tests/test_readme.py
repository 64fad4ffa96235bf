"""The README's Python examples run as written (in one namespace, in order). About 10 s."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_examples_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 3
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)  # noqa: S102 (our own README)
    env = namespace["env"]  # the last example's: the user reference
    obs, _ = env.reset(seed=0)
    policy = namespace["omni_gym"].make_baseline(env)
    for _ in range(300):
        obs, _, _, _, info = env.step(policy(obs))
    assert info["position_error"] < 5e-3 and info["stage"] == 0
    assert np.isfinite(obs).all()
