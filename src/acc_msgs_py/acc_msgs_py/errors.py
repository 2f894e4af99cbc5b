"""Named errors of the contract package."""

from __future__ import annotations


class ContractError(Exception):
    """Base class of every error raised by acc_msgs_py."""


class ImageConversionError(ContractError):
    """An image message cannot be turned into an RGB array (size, buffer or encoding)."""


class EstimateError(ContractError):
    """A headway estimate, member set or command is not finite or has a negative variance."""


class BagError(ContractError):
    """A bag cannot be written or read."""


class BagTruncatedError(BagError):
    """A bag ends before its last chunk was completed (the writer was killed)."""


class DatasetError(ContractError):
    """A dataset directory is missing, partial or corrupted."""
