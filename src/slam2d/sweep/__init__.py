"""Sweeps and benchmarks: many ``slam2d run`` tasks over (log x estimator x parameters x seed).

:mod:`~slam2d.sweep.spec` reads and checks the sweep file, :mod:`~slam2d.sweep.tasks` expands it
into tasks keyed by a hash, :mod:`~slam2d.sweep.execute` runs one task through the code path of
``slam2d run``, :mod:`~slam2d.sweep.runner` runs them on Ray or a process pool,
:mod:`~slam2d.sweep.results` writes results.csv, summary.md and the plots,
:mod:`~slam2d.sweep.benchmark` finds the logs of a data folder and writes the benchmark table and
:mod:`~slam2d.sweep.commands` holds the ``sweep`` and ``benchmark`` commands. Ray is imported
only by the Ray backend. This package sits in the CLI's layer (a task runs the CLI's run path).
"""
