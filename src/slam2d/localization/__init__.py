"""Monte Carlo localization in a fixed map (``slam2d localize``).

- :mod:`~slam2d.localization.likelihood_field`: the map's likelihood field of beam end points
  and the per-particle scan log-likelihood (Probabilistic Robotics ch. 6.4);
- :mod:`~slam2d.localization.kld`: KLD-sampling's bound on the particle count (Fox 2003);
- :mod:`~slam2d.localization.resampling`: low-variance resampling;
- :mod:`~slam2d.localization.mcl`: the particle filter (AMCL's MCL with recovery, ch. 8);
- :mod:`~slam2d.localization.cluster`: the reported pose and spread of the best cluster;
- :mod:`~slam2d.localization.tracker`: the scan tracking (old map + rolling local map);
- :mod:`~slam2d.localization.session`: the loop over a log's frames.

Frames: every pose is the robot base in the map frame (m, m, rad); scan points enter in the
robot frame. The map is only read.
"""
