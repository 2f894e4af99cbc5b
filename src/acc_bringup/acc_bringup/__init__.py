"""The ACC stack's application layer.

It depends on every core package and none of them depends on it: :mod:`acc_bringup.cli`
is the ``acc`` command; :mod:`acc_bringup.run` and :mod:`acc_bringup.launcher` run the
ROS graph (``acc run``, ``acc replay``) and the launch file starts it for ``ros2
launch``; :mod:`acc_bringup.engine` is the same closed loop in one process;
:mod:`acc_bringup.cases` and :mod:`acc_bringup.report` evaluate runs.
"""

from __future__ import annotations

from acc_bringup.errors import BringupError, RunError

__all__ = ['BringupError', 'RunError']
