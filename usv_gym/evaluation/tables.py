"""The CSV tables of an evaluation: ``metrics.csv`` (one row per episode) and ``summary.csv`` (one row per
scenario × controller × metric), and :func:`write_output`, the atomic writer every output file goes through."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

from usv_gym.cli import UsageError
from usv_gym.io import atomic_write_bytes

from .records import RECORD_KEYS

__all__ = ["SUMMARY_COLUMNS", "metrics_csv", "summary_csv", "write_metrics_csv", "write_output", "write_summary_csv"]

SUMMARY_COLUMNS = ("scenario", "controller", "metric", "n", "n_lost", "n_finite", "n_nan", "mean", "std")
SUMMARY_COLUMNS += ("ci95_low", "ci95_high", "median")


def write_output(path: Path, data: bytes | str) -> None:
    """An output file, atomically; a failure (read-only or full disk) is a one-line :class:`UsageError`."""
    try:
        atomic_write_bytes(path, data)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None


def _csv(columns: Sequence[str], rows: Sequence[dict]) -> str:
    """Floats to 6 significant digits (``nan``, ``inf`` as Python prints them), ``None`` as an empty cell."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def metrics_csv(rows: Sequence[dict]) -> str:
    """metrics.csv: one row per episode, the columns :data:`RECORD_KEYS` (``lost`` True/False, ``sea_state``
    empty when the disturbance does not use one, metrics to 6 significant digits, ``nan`` for an empty
    steady window, ``inf`` for never converged, ``error`` empty unless the controller raised)."""
    return _csv(RECORD_KEYS, rows)


def summary_csv(summary: Sequence[dict]) -> str:
    """summary.csv: :func:`usv_gym.evaluation.stats.summary_rows`, columns :data:`SUMMARY_COLUMNS`."""
    return _csv(SUMMARY_COLUMNS, summary)


def write_metrics_csv(path: Path, rows: Sequence[dict]) -> None:
    write_output(path, metrics_csv(rows))


def write_summary_csv(path: Path, summary: Sequence[dict]) -> None:
    write_output(path, summary_csv(summary))
