"""Speed benchmarks of usv-gym against Gymnasium's own environments (not part of the test suite).

    python -m benchmarks                 # all benchmarks, table + benchmarks/results.json + benchmarks/scaling.png
    python -m benchmarks --quick         # shorter runs (a smoke test; B6 on shortened episodes)
    python -m benchmarks --only B1,B3    # a subset
    python -m benchmarks --help

Every target is a ratio to a Gymnasium env measured in the same run (shared machines are noisy), so
each benchmark and its reference are timed back to back, ``--repeat`` times, and the medians compared.
Benchmarks whose pieces do not exist yet print "not available (reason)" instead of a number.
"""
