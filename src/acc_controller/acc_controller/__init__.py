"""The controller: the paper's chance-constrained stochastic MPC as an OSQP QP, its
profiles (``paper``, ``safe``), the prediction of Prop. 2, the lead-state filter, the
supervisor (estimate history, watchdog, fallback) and the ``controller_node``.

This package's top level only names its errors and :data:`NATIVE`, which core runs:
the compiled modules where a current build exists (:mod:`acc_controller.native`), else
the interpreted ones. Import the modules you use.
"""

from __future__ import annotations

from acc_controller.errors import ControllerError, InputError, ParameterError
from acc_controller.native import NativeState, activate

NATIVE: NativeState = activate(__path__)
"""Whether the tick's modules run compiled, and why (decided once, at import)."""

__all__ = ['NATIVE', 'ControllerError', 'InputError', 'ParameterError']
