"""The simulator: a longitudinal car-following plant, lead speed profiles, a stereo
camera renderer, scenarios, dataset generation, the closed loop's schedule
(:mod:`acc_sim.loop`) and the ``sim_node`` and ``replay_node`` that publish the contract.

Modules are imported on use (the renderer pulls in OpenCV); this package's top level
only names its errors.
"""

from __future__ import annotations

from acc_sim.errors import ProfileError, RenderError, ScenarioError, SimError

__all__ = ['ProfileError', 'RenderError', 'ScenarioError', 'SimError']
