"""Perception: the deep ensemble of heterogeneous CNN regressors that estimates the
headway from a stereo pair as a Gaussian (backbones, training with the Gaussian NLL,
checkpoints, evaluation, fast inference) and the ``perception_node``.

Modules are imported on use (torch is heavy); this package's top level only names its
errors.
"""

from __future__ import annotations

from acc_perception.errors import (
    CheckpointError,
    ModelConfigError,
    PerceptionError,
    TrainingError,
)

__all__ = ['CheckpointError', 'ModelConfigError', 'PerceptionError', 'TrainingError']
