"""Speed benchmarks of usv-gym against Gymnasium's own environments (not part of the test suite).

    python -m benchmarks                 # B1-B8 and the scaling curve, into runs/benchmarks/<UTC time>/
    python -m benchmarks --quick         # shorter runs (a smoke test; B6 on shortened episodes)
    python -m benchmarks --only B1,B3 --out DIR
    python -m benchmarks --only B8       # cold start in a fresh clone (B8T, the test run cold/warm: opt-in)
    python -m benchmarks --profile       # where a step's time goes, per part, at N = 1, 256, 4096
    python -m benchmarks --record        # record the run as this machine's numbers (benchmarks/results/)
    python -m benchmarks --table         # markdown table of every machine recorded
    python -m benchmarks --help

Every target is a ratio to a Gymnasium env measured in the same run (shared machines are noisy), so
each benchmark and its reference are timed back to back, ``--repeat`` times, and the medians compared.
Benchmarks whose pieces do not exist yet print "not available (reason)". Nothing under ``benchmarks/``
is written without ``--record`` (see :mod:`benchmarks.record`).
"""
