"""Helpers shared by the project's rclpy nodes: parameters from dataclasses, diagnostics,
rate-limited error counting and the Jazzy ``main()`` idiom."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any, Callable, Sequence, TypeVar

T = TypeVar('T')


def declare_dataclass(node: Any, cls: type[T], docs: dict[str, str], *, prefix: str = '',
                      defaults: T | None = None) -> T:
    """Declare one ROS parameter per field of the frozen dataclass ``cls`` and build it.

    Each parameter gets a descriptor with the field's documentation; the dataclass's own
    ``__post_init__`` validates the values, so a bad ``-p name:=value`` fails at start-up
    with the dataclass's named error.
    """
    from rcl_interfaces.msg import ParameterDescriptor, ParameterType

    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if defaults is not None:
            default = getattr(defaults, f.name)
        elif f.default is not dataclasses.MISSING:
            default = f.default
        else:
            default = f.default_factory()  # type: ignore[misc,operator]
        original = default
        desc = ParameterDescriptor(description=docs.get(f.name, f.name))
        is_str_list = isinstance(default, tuple) and 'str' in str(f.type)
        if is_str_list:
            desc.type = ParameterType.PARAMETER_STRING_ARRAY
            default = [str(x) for x in default]
        elif isinstance(default, tuple):
            desc.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            default = [float(x) for x in default]
        if isinstance(default, list) and not default:
            # an empty list carries no type: declare by type, read None as empty
            from rclpy.parameter import Parameter
            kind = (Parameter.Type.STRING_ARRAY if is_str_list
                    else Parameter.Type.DOUBLE_ARRAY)
            value = node.declare_parameter(prefix + f.name, kind, desc).value or []
        else:
            value = node.declare_parameter(prefix + f.name, default, desc).value
        if is_str_list:
            value = tuple(str(x) for x in value)
        elif isinstance(original, tuple):
            value = tuple(float(x) for x in value)
        elif isinstance(original, float) and isinstance(value, int):
            value = float(value)
        values[f.name] = value
    return cls(**values)


def diagnostic_status(name: str, level: int, message: str, values: dict[str, Any],
                      hardware_id: str = 'acc') -> Any:
    """Build a ``diagnostic_msgs/DiagnosticStatus`` with key/value pairs."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id)
    status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in values.items()]
    return status


class Counter:
    """Count rejected inputs per reason and log each reason at most every ``period_s``."""

    def __init__(self, logger: Any, period_s: float = 2.0) -> None:
        """Wrap a node logger."""
        self.counts: dict[str, int] = {}
        self._logger = logger
        self._period = period_s

    def reject(self, reason: str, detail: str) -> None:
        """Count and (rate-limited) log one rejection."""
        self.counts[reason] = self.counts.get(reason, 0) + 1
        self._logger.warning(f'rejected {reason} (#{self.counts[reason]}): {detail}',
                             throttle_duration_sec=self._period)

    @property
    def total(self) -> int:
        """All rejections so far."""
        return sum(self.counts.values())


def run_node(factory: Callable[[], Any], description: str,
             argv: Sequence[str] | None = None) -> int:
    """The Jazzy main idiom with a ``--help`` that works without starting ROS."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.utilities import remove_ros_args

    args = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog=args[0].rsplit('/', 1)[-1], description=description,
        epilog='ROS arguments follow --ros-args: -r old:=new remaps a topic, -p name:=value '
               'sets a parameter, --params-file f.yaml loads parameters.')
    parser.parse_args(remove_ros_args(args)[1:])
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
