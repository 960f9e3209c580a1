"""The engine: one compiled implementation of every model step, for every policy.

* :mod:`crnsim.engine.jit` — the ``njit`` every step is compiled with (and its pure-Python
  fallback);
* the steps themselves live with their stage: the filter in :mod:`crnsim.kalman`, the node
  stage in :mod:`crnsim.nodes`, the fusion rules in :mod:`crnsim.fusion`, the FC steps in
  :mod:`crnsim.fusion_center`, each built-in policy's scoring and selection in its module of
  :mod:`crnsim.policies`;
* :mod:`crnsim.engine.loop` — the loop over update periods that runs them, compiled for the
  built-in policies and driven from Python for any other.
"""
