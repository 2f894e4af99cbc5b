"""Named errors of the controller package."""

from __future__ import annotations


class ControllerError(Exception):
    """Base class of every error raised by acc_controller."""


class ParameterError(ControllerError):
    """An MPC parameter is out of its valid range (the message names it)."""


class InputError(ControllerError):
    """A controller input (estimate, speed, acceleration) is NaN, infinite or negative."""
