"""slam2d: 2D laser SLAM toolkit (particle filters, RBPF, Kd-ICP graph SLAM)."""

import os as _os

# idle OpenMP threads of numba's pool sleep rather than spin (see slam2d.threads)
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
