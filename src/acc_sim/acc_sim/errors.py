"""Named errors of the simulator package."""

from __future__ import annotations


class SimError(Exception):
    """Base class of every error raised by acc_sim."""


class ScenarioError(SimError):
    """A scenario file or parameter set is invalid (the message names the key)."""


class ProfileError(SimError):
    """A lead speed profile cannot be built (bad parameters, unreadable file)."""


class RenderError(SimError):
    """The renderer was given an impossible camera or scene."""
