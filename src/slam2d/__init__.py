"""slam2d: 2D laser SLAM toolkit (particle filters, RBPF, Kd-ICP graph SLAM)."""

__version__ = "0.1.0"
