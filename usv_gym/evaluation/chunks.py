"""Chunk files: the per-episode records of one chunk of seeds, ``<out>/episodes/<scenario>/<k>_seeds<a>-<b>.json``.

A chunk file is written atomically when its chunk finishes (:func:`write_chunk`, floats at full precision)
and reused by a resumed campaign only if it is exactly what this campaign would write (:func:`read_chunk`):
same :func:`fingerprint` (scenario fields, controllers, threshold, the bytes of the policy files behind
them), same seeds and schema. Anything else in its place is reported with the reason and recomputed.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from usv_gym import __version__ as LIBRARY_VERSION
from usv_gym.cli import UsageError
from usv_gym.io import atomic_write_json
from usv_gym.metrics import METRIC_NAMES

from .records import RECORD_KEYS

__all__ = [
    "CHUNK_KEYS",
    "EPISODES_FORMAT",
    "InvalidChunk",
    "check_chunk",
    "chunk_path",
    "fingerprint",
    "load_chunk",
    "read_chunk",
    "split_chunks",
    "write_chunk",
]

EPISODES_FORMAT = 2  # version of the <out>/episodes/<scenario>/<chunk>.json files
CHUNK_KEYS = frozenset({"format", "fingerprint", "scenario", "controllers", "seeds", "rows"})


def split_chunks(seeds: Sequence[int], chunk_size: int) -> list[list[int]]:
    """``seeds`` in consecutive chunks of ``chunk_size`` (the last one may be shorter)."""
    seeds = list(seeds)
    return [seeds[i : i + chunk_size] for i in range(0, len(seeds), chunk_size)]


def chunk_path(ep_dir: Path, k: int, chunk: list[int]) -> Path:
    """The file of chunk ``k`` (seeds ``chunk``) in the scenario's episode directory."""
    return ep_dir / f"{k:04d}_seeds{chunk[0]}-{chunk[-1]}.json"


def _file_digest(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def fingerprint(
    scenario,
    names: Sequence[str],
    threshold: float,
    policy_files: Mapping[str, Sequence[Path]] | None = None,
    settings: Mapping[str, Mapping[str, str]] | None = None,
) -> str:
    """What a chunk's rows depend on besides its seeds: the resolved scenario (every field), the controllers
    in order, the convergence threshold, the bytes of the policy files behind the controllers
    (``policy_files``: name → files, e.g. :meth:`ControllerRegistry.policy_files`), how a controller is run
    (``settings``: name → mapping, e.g. RL-SMC's inference mode, :meth:`ControllerRegistry.settings`) and the
    library's version (a run resumed after an upgrade starts its chunks afresh)."""
    files = policy_files or {}
    policies = {nm: [_file_digest(Path(f)) for f in files.get(nm, [])] for nm in names}
    how = {nm: {str(k): str(v) for k, v in (settings or {}).get(nm, {}).items()} for nm in names}
    key = {
        "format": EPISODES_FORMAT,
        "scenario": repr(scenario),
        "controllers": list(names),
        "threshold": repr(float(threshold)),
        "policies": policies,
        "settings": how,
        "version": LIBRARY_VERSION,
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def write_chunk(path: Path, fp: str, scenario: str, names: list[str], seeds: list[int], records: list) -> list:
    """Write one finished chunk's records at full precision (JSON floats round-trip exactly), atomically.
    Whatever is not a regular file in its place (a directory) is moved aside to ``<name>.invalid``."""
    try:
        if path.is_dir() or (path.exists() and not path.is_file()):
            aside = path.with_name(path.name + ".invalid")
            k = 0
            while aside.exists() or aside.is_symlink():
                k += 1
                aside = path.with_name(f"{path.name}.invalid{k}")
            path.rename(aside)
        atomic_write_json(
            path,
            {
                "format": EPISODES_FORMAT,
                "fingerprint": fp,
                "scenario": scenario,
                "controllers": names,
                "seeds": seeds,
                "rows": records,
            },
        )
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    return records


class InvalidChunk(ValueError):
    """A file in a chunk's place that is not a valid chunk for these settings (the reason is the message)."""


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check_chunk(data, fp: str, names: list[str], seeds: list[int], scenario: str | None, vessel: str | None) -> list:
    """The records of a parsed chunk file if it is exactly what this run would write, else :class:`InvalidChunk`.

    Schema: the keys :data:`CHUNK_KEYS`; format, fingerprint, controllers and seeds equal to this run's; one
    row per controller × seed in order, each with exactly the keys :data:`RECORD_KEYS`, of their types (no
    booleans for numbers). An episode that was not lost has finite metrics (t_conv may be +inf: it never
    converged); NaN (and infinities) appear only in lost episodes (steady window empty, non-finite state,
    a failing controller, which also sets ``error``)."""
    if not isinstance(data, dict) or set(data) != CHUNK_KEYS:
        got = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise InvalidChunk(f"keys {got}, expected {sorted(CHUNK_KEYS)}")
    if not _is_int(data["format"]) or data["format"] != EPISODES_FORMAT:
        raise InvalidChunk(f"format {data['format']!r}, expected {EPISODES_FORMAT}")
    if data["fingerprint"] != fp:
        raise InvalidChunk("made with other settings (fingerprint differs)")
    if scenario is not None and data["scenario"] != scenario:
        raise InvalidChunk(f"scenario {data['scenario']!r}, expected {scenario!r}")
    if data["controllers"] != names or not isinstance(data["seeds"], list) or not all(map(_is_int, data["seeds"])):
        raise InvalidChunk("controllers or seeds differ")
    if data["seeds"] != seeds:
        raise InvalidChunk("controllers or seeds differ")
    records = data["rows"]
    expected = [(nm, s) for nm in names for s in seeds]
    if not isinstance(records, list) or len(records) != len(expected):
        raise InvalidChunk(f"rows is not a list of {len(expected)} episodes")
    for r, (nm, seed) in zip(records, expected):
        if not isinstance(r, dict) or set(r) != set(RECORD_KEYS):
            extra = sorted(set(r) - set(RECORD_KEYS)) if isinstance(r, dict) else type(r).__name__
            raise InvalidChunk(f"an episode record has the wrong keys (unexpected: {extra})")
        where = f"episode ({nm}, seed {seed})"
        if r["controller"] != nm or not _is_int(r["seed"]) or r["seed"] != seed:
            raise InvalidChunk(f"rows out of order at {where}")
        if (scenario is not None and r["scenario"] != scenario) or (vessel is not None and r["vessel"] != vessel):
            raise InvalidChunk(f"{where}: scenario or vessel differ")
        if not (r["sea_state"] is None or (_is_int(r["sea_state"]) and 0 <= r["sea_state"] <= 6)):
            raise InvalidChunk(f"{where}: sea_state {r['sea_state']!r} is not an integer 0..6 or null")
        if not isinstance(r["lost"], bool) or not isinstance(r["error"], str) or (r["error"] and not r["lost"]):
            raise InvalidChunk(f"{where}: lost must be a boolean and error a string (set only if lost)")
        for k in METRIC_NAMES:
            v = r[k]
            if not _is_number(v):
                raise InvalidChunk(f"{where}: {k} = {v!r} is not a number")
            if not r["lost"] and not (math.isfinite(v) or (k == "t_conv" and v == math.inf)):
                raise InvalidChunk(f"{where}: {k} = {v!r} is not finite in an episode that was not lost")
    return records


def read_chunk(
    path: Path, fp: str, names: list[str], seeds: list[int], scenario: str | None = None, vessel: str | None = None
) -> tuple[list | None, str | None]:
    """(records, None) for a valid chunk; (None, None) if there is none; (None, reason) for anything else in
    its place (unreadable, a directory, too big, not JSON, nested too deep, not this run's schema)."""
    if not (path.exists() or path.is_symlink()):
        return None, None
    try:
        if not path.is_file():
            return None, "not a regular file"
        limit = 65536 + 4096 * len(names) * len(seeds)  # a row is well under 1 KiB
        with open(path, "rb") as f:
            raw = f.read(limit + 1)
        if len(raw) > limit:
            return None, f"larger than {limit} bytes"
        return check_chunk(json.loads(raw), fp, names, seeds, scenario, vessel), None
    except InvalidChunk as exc:
        return None, str(exc)
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or exc})"
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        return None, f"not valid JSON ({type(exc).__name__})"


def load_chunk(path: Path, fp: str, names: list[str], seeds: list[int], **expect) -> list | None:
    """The records of a valid finished chunk, or None if the file is missing or not a valid chunk (see
    :func:`read_chunk`)."""
    return read_chunk(path, fp, names, seeds, **expect)[0]
