"""The ``slam2d`` console command: stop signals are handled before anything heavy is imported.

Importing the CLI (typer, rich, numpy, numba) takes most of a second; a Ctrl-C or SIGTERM in
that time gives one line and exit code 128 + signal, not a traceback.
"""

from __future__ import annotations

import sys

from slam2d import signals


def main() -> None:
    """Install the stop-signal handlers, then run the CLI."""
    signals.install()
    try:
        from slam2d.cli import main as cli_main
    except signals.Stopped as exc:
        sys.stderr.write(f"interrupted ({signals.signal_name(exc.signum)})\n")
        sys.exit(signals.exit_code(exc.signum))
    cli_main()
