"""The controller: the paper's chance-constrained stochastic MPC as an OSQP QP, its
profiles (``paper``, ``safe``), the prediction of Prop. 2, the lead-state filter, the
supervisor (estimate history, watchdog, fallback) and the ``controller_node``.

This package's top level only names its errors; import the modules you use.
"""

from __future__ import annotations

from acc_controller.errors import ControllerError, InputError, ParameterError

__all__ = ['ControllerError', 'InputError', 'ParameterError']
