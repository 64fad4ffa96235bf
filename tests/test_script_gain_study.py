"""Smoke test of baselines.experiments.gain_study: the real entry point on a tiny budget, and the law it varies."""

from __future__ import annotations

from baselines.experiments import gain_study


def test_gain_study_prints_a_row_per_scenario_and_gain(capsys):
    rc = gain_study.main(["--episodes", "1", "--duration", "2.5", "--scenarios", "nominal", "payload",
                          "--gains", "200,150", "400,60", "--wheel-model", "ideal", "--workers", "1"])
    assert rc == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| nominal")
            or line.startswith("| payload")]
    assert len(rows) == 4


def test_stiffer_gains_track_better_on_the_ideal_plant():
    """The headroom the README quotes: K_P = 400, K_D = 60 beats the paper's 200/150 on the same law."""
    _, _, _, paper, _ = gain_study.run(("nominal", 200.0, 150.0, 1, 6.0, "ideal"))
    _, _, _, stiff, _ = gain_study.run(("nominal", 400.0, 60.0, 1, 6.0, "ideal"))
    assert stiff < 0.5 * paper
