"""Where an evaluation writes: committed results only for the runs that made them, everything else apart.

* The default campaign (:class:`~usv_gym.evaluation.campaign.Campaign` with every field at its default,
  i.e. plain ``python evaluate.py``) writes ``results/paper/``, which it reproduces byte for byte.
* Any other campaign writes ``runs/evaluate/<slug>/`` (untracked), the slug derived from its scenarios and
  what it changes (:func:`run_slug`), unless an output directory is given.
* Nothing else writes into ``results/`` (the committed results) unless asked with ``update_results``
  (``--update-results``): then a campaign without an explicit output directory writes
  ``results/paper`` (paper scenarios) or ``results/<scenarios>`` — how ``results/random`` is regenerated.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

from usv_gym.cli import UsageError

from .campaign import PAPER_SCENARIOS, Campaign

__all__ = [
    "RESULTS",
    "RUNS",
    "default_out",
    "is_default",
    "check_out",
    "matrix_out",
    "results_dir",
    "run_slug",
    "seed_ranges",
]

RESULTS = "results"  # committed results, below the repository root
RUNS = Path("runs") / "evaluate"  # untracked runs (runs/ is in .gitignore)
_MAX_SLUG = 120


def is_default(campaign: Campaign, registry) -> bool:
    """Whether ``campaign`` computes what plain ``python evaluate.py`` computes (controllers resolved)."""
    return campaign.resolved(registry) == Campaign().resolved(registry)


def seed_ranges(seeds) -> str:
    """'100000-100099' for consecutive seeds, '1,5,7' otherwise (as --seeds takes them)."""
    parts, seeds = [], list(seeds)
    i = 0
    while i < len(seeds):
        j = i
        while j + 1 < len(seeds) and seeds[j + 1] == seeds[j] + 1:
            j += 1
        parts.append(str(seeds[i]) if i == j else f"{seeds[i]}-{seeds[j]}")
        i = j + 1
    return ",".join(parts)


def run_slug(campaign: Campaign, registry) -> str:
    """A directory name for ``campaign``: its scenarios, then ``__``-separated what differs from the defaults
    (overrides ``field=value``, seeds, controllers, threshold, model, study and figure settings).
    Safe characters only; a long one is cut and given a hash of the whole, so different runs never share it."""
    c, d = campaign.resolved(registry), Campaign(scenarios=campaign.scenarios).resolved(registry)
    parts = ["+".join(c.scenarios)]
    parts += [f"{k}={v}" for k, v in sorted(c.overrides.items())]
    if c.seeds != d.seeds:
        parts.append(f"seeds{seed_ranges(c.seeds)}")
    if c.controllers != d.controllers:
        parts.append(",".join(c.controllers))
    if c.threshold is not None:
        parts.append(f"threshold={c.threshold:g}")
    if c.model is not None:
        parts.append("model-" + hashlib.sha256(str(Path(c.model).resolve()).encode()).hexdigest()[:8])
    if (c.study_distances, c.study_headings) != (d.study_distances, d.study_headings):
        key = repr((c.study_distances, c.study_headings)).encode()
        parts.append("study-" + hashlib.sha256(key).hexdigest()[:8])
    if not c.study:
        parts.append("no-study")
    if not c.figures:
        parts.append("no-figures")
    slug = re.sub(r"[^A-Za-z0-9._=+,-]+", "_", "__".join(parts)).strip("._") or "run"
    if len(slug) > _MAX_SLUG:
        slug = slug[: _MAX_SLUG - 11] + "-" + hashlib.sha256(slug.encode()).hexdigest()[:10]
    return slug


def results_dir(campaign: Campaign, root: Path) -> Path:
    """The committed results directory of ``campaign``'s scenarios: results/paper or results/<scenarios>."""
    name = "paper" if set(campaign.scenarios) <= set(PAPER_SCENARIOS) else "-".join(campaign.scenarios)
    return Path(root) / RESULTS / name


def default_out(campaign: Campaign, registry, root: Path, update_results: bool = False) -> Path:
    """Where ``campaign`` writes without an explicit output directory (see the module docstring)."""
    if update_results or is_default(campaign, registry):
        return results_dir(campaign, root)
    return Path(root) / RUNS / run_slug(campaign, registry)


def matrix_out(seeds, root: Path, update_results: bool = False) -> Path:
    """Where the coverage matrix (:mod:`usv_gym.coverage`) over ``seeds`` writes: results/matrix for the
    committed seeds 0-2 (or with ``update_results``), else runs/evaluate/matrix__seeds<seeds>."""
    if list(seeds) == [0, 1, 2] or update_results:
        return Path(root) / RESULTS / "matrix"
    return Path(root) / RUNS / f"matrix__seeds{seed_ranges(seeds)}"


def _inside(path: Path, top: Path) -> bool:
    try:
        path.resolve().relative_to(top.resolve())
        return True
    except ValueError:
        return False


def check_out(out: Path, root: Path, allowed: Path | None = None, update_results: bool = False) -> Path:
    """``out`` if it may be written: outside ``root/results`` or equal to ``allowed`` (the default run's own
    directory) or with ``update_results``; else :class:`UsageError`."""
    out = Path(out)
    if update_results or not _inside(out, Path(root) / RESULTS):
        return out
    if allowed is not None and out.resolve() == Path(allowed).resolve():
        return out
    raise UsageError(
        f"--out {out} is inside the committed results ({Path(root) / RESULTS}); this run would overwrite them "
        "with other numbers. Choose another --out, or pass --update-results to regenerate them on purpose"
    )
