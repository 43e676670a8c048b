"""Evaluation as a library: closed-loop campaigns of controllers over scenarios and seeds.

    from usv_gym.evaluation import Campaign, run_campaign

    result = run_campaign(Campaign(scenarios=("random",), controllers=("pid", "aismc-ndo"), seeds=range(4),
                                   overrides={"horizon": 40.0, "steady_from": 20.0}), out="runs/demo")
    result.summary      # mean, std, Student-t CI per scenario × controller × metric

Modules, each with a small public API (``__all__``):

* :mod:`.runner` — one closed-loop run of a scenario: every controller batched over its seeds in one vector env.
* :mod:`.registry` — :class:`ControllerRegistry`: controller names, incl. ``rl-smc`` (a policy) and
  ``aismc-ndo-tuned`` (a tuned-gains file), without touching ``controllers.CONTROLLERS``.
* :mod:`.campaign` — :class:`Campaign` (what to compute) and :func:`run_campaign`: chunks, resume, output
  lock, backends (:func:`usv_gym.parallel.run_tasks`); :mod:`.chunks` (chunk files, fingerprint),
  :mod:`.records` (per-episode records), :mod:`.lock` (one evaluation per output directory).
* :mod:`.stats` — means, the Student-t summary, paired bootstrap ratios.
* :mod:`.tables` — ``metrics.csv`` and ``summary.csv``; :mod:`.figures` — the PNG figures;
  :mod:`.report` — ``report.md`` written from the numbers and the vessel; :mod:`.units` — units by magnitude.
* :mod:`.outputs` — where a run writes (committed results only on purpose).

``evaluate.py`` is the command line over this package.
"""

from .campaign import Campaign, CampaignResult, run_campaign
from .registry import ControllerRegistry
from .runner import EpisodeFault, Run, fixed_time_study, run_scenario
from .stats import summary_rows

__all__ = [
    "Campaign",
    "CampaignResult",
    "ControllerRegistry",
    "EpisodeFault",
    "Run",
    "fixed_time_study",
    "run_campaign",
    "run_scenario",
    "summary_rows",
]
