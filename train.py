#!/usr/bin/env python
"""Train the RL-SMC gain tuner (SB3 PPO on ``USVGainTuning-v0``), or resume a run: a thin CLI over
:mod:`agents.ppo` (``agents.ppo.train_main``; every flag is explained in ``python train.py --help``).

python train.py                                   # default config, seed 0 → runs/ppo_gain_tuning-seed0/
python train.py --total-timesteps 50000 --name quick
python train.py --resume runs/quick --total-timesteps 100000
python train.py --name quick --overwrite            # delete runs/quick/ and start again
python train.py --seeds 0-4 --backend processes   # one task per seed → runs/ppo_gain_tuning/seed{0..4}/
python train.py --seeds 0-7 --backend dask --scheduler tcp://head:8786

Seeds (usv_gym.seeds): training seeds lie in 0-99999 (sub-env i of seed k is seeded k + i); the best model of a
run is chosen on validation episodes 200000+ (``--eval-episodes``, 50 by default); held-out seeds 100000+ are
refused here and kept for evaluate.py's final tables.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:  # run from anywhere, before the package is (re)installed
    sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    from agents.ppo import train_main

    return train_main(argv)


if __name__ == "__main__":
    sys.exit(main())
