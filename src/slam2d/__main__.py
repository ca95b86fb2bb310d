"""``python -m slam2d``: the ``slam2d`` command."""

from slam2d.entry import main

main()
