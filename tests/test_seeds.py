"""usv_gym.seeds: the episode-seed ranges are disjoint and the CLIs refuse held-out seeds."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import pytest

from usv_gym import seeds

ROOT = Path(__file__).resolve().parents[1]


def test_ranges_are_disjoint_and_cover_what_the_code_uses():
    for (na, a), (nb, b) in itertools.combinations(seeds.RANGES.items(), 2):
        assert a.stop <= b.start or b.stop <= a.start, (na, nb)
        assert not set(a[:1000]) & set(b[:1000])
    # the committed held-out results (results/random: 100200-100299) lie in the held-out range
    assert all(s in seeds.HELD_OUT for s in range(100_000, 100_300))  # every slice opened so far
    assert seeds.range_of(5) == "training" and seeds.range_of(200_049) == "validation"
    assert seeds.range_of(300_000) == "tuner" and seeds.range_of(10**7) is None
    assert seeds.validation_seeds(50) == list(range(200_000, 200_050))
    assert seeds.tuner_seeds(3) == [300_000, 300_001, 300_002]
    with pytest.raises(ValueError, match="validation episodes"):
        seeds.validation_seeds(0)


def test_the_old_names_point_at_the_seeds_module():
    from agents.gain_tuning import HELD_OUT_SEEDS

    assert HELD_OUT_SEEDS is seeds.HELD_OUT


def test_checks_name_the_ranges():
    with pytest.raises(ValueError, match="held-out seeds"):
        seeds.check_not_held_out([3, 100_005], "episodes")
    seeds.check_not_held_out([3, 200_000], "episodes")
    with pytest.raises(ValueError, match="outside the training range"):
        seeds.check_training_seeds([99_999], n_envs=8)  # sub-env 7 would be seeded 100006 (held-out)
    seeds.check_training_seeds([0, 4, 99_992], n_envs=8)


def test_evaluation_warning_only_for_fitted_controllers_on_fitted_seeds():
    warn = seeds.evaluation_seed_warning
    assert warn([0, 1], ["rl-smc", "pid"], randomised=True) and "training" in warn([0], ["rl-smc"], True)
    assert "validation" in warn([200_000], ["aismc-ndo-tuned"], True)
    assert warn([100_000, 100_001], ["rl-smc", "aismc-ndo-tuned"], True) is None  # held-out: the fair table
    assert warn([0, 1], ["pid", "aismc-ndo"], True) is None  # nothing was fitted on them
    assert warn([0], ["rl-smc"], randomised=False) is None  # the paper scenarios are deterministic


def _run(*args):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_train_refuses_held_out_seeds_with_one_line(tmp_path):
    for flags in (["--seed", "100000"], ["--seeds", "0,99998-99999"]):
        res = _run(str(ROOT / "train.py"), *flags, "--out", str(tmp_path), "--no-progress")
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1 and lines[0].startswith("train.py: error: "), res.stderr
        assert "training range" in lines[0]
    assert not any(tmp_path.iterdir())  # refused before anything was written


def test_evaluate_warns_when_a_tuned_controller_runs_on_the_seeds_it_was_tuned_on(tmp_path, capsys):
    import evaluate

    argv = ["--scenarios", "random", "--controllers", "aismc-ndo-tuned", "--set", "horizon=2", "--set", "steady_from=1"]
    argv += ["--no-figures", "--no-study", "--quiet", "--out", str(tmp_path / "x")]
    assert evaluate.main([*argv, "--seeds", "300000"]) == 0
    assert "aismc-ndo-tuned evaluated on tuner seeds" in capsys.readouterr().err
    assert evaluate.main([*argv[:-1], str(tmp_path / "y"), "--seeds", "100000"]) == 0
    assert "warning" not in capsys.readouterr().err
