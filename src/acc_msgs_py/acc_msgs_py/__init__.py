"""The ACC stack's topic contract, message converters, dataset format and bag I/O.

Every node imports topic names, types, QoS and frames from :mod:`acc_msgs_py.contract`;
:mod:`acc_msgs_py.convert` turns messages into typed values and back;
:mod:`acc_msgs_py.bag` writes and reads rosbag2 MCAP bags; :mod:`acc_msgs_py.dataset`
is the on-disk training-data format.
"""

from __future__ import annotations

from acc_msgs_py.errors import (
    BagError,
    BagTruncatedError,
    ContractError,
    DatasetError,
    EstimateError,
    ImageConversionError,
)

__all__ = [
    'BagError',
    'BagTruncatedError',
    'ContractError',
    'DatasetError',
    'EstimateError',
    'ImageConversionError',
]
