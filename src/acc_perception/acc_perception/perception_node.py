"""``perception_node``: the deep ensemble as a ROS 2 node (a thin adapter).

Pairs ``/camera/{left,right}/image_raw`` by exact stamp, runs the ensemble on the newest
complete pair in a worker thread (older pairs are skipped and counted, never queued),
and publishes ``/perception/headway`` (stamped with the pair's stamp),
``/perception/headway/members`` and ``/diagnostics``.
"""

from __future__ import annotations

import functools
import threading
import time
from dataclasses import dataclass
from typing import Any, NoReturn

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node

from acc_msgs_py import contract, convert
from acc_msgs_py.endpoint_audit import EndpointAudit
from acc_msgs_py.errors import ContractError
from acc_msgs_py.node_util import (
    Counter,
    MatchReporter,
    declare_dataclass,
    diagnostic_status,
    run_node,
)
from acc_msgs_py.publish_log import PublishLog
from acc_perception.diagnostics import PairStats, estimate_messages
from acc_perception.errors import PerceptionError
from acc_perception.inference import HeadwayEstimator, InferenceOptions, PairEstimate
from acc_perception.pairing import StereoPairer
from acc_perception.shipped import DEFAULT_CHECKPOINT_NAME, checkpoint_help


@dataclass(frozen=True)
class PerceptionParams:
    """Node parameters."""

    checkpoint: str = ''          # '' = the shipped default ensemble; or a shipped name
    device: str = 'cpu'
    threads: int = 0
    precision: str = 'auto'
    pair_buffer: int = 8
    jit: bool = True
    fold: bool = True
    warmup_image_size: int = 224
    warmup_image_width: int = 0
    image_qos: str = 'sensor_data'
    idle_report_s: float = 1.0
    publish_log: str = ''

    def __post_init__(self) -> None:
        """Validate."""
        if not self.idle_report_s > 0:
            raise PerceptionError(f'idle_report_s must be > 0, got {self.idle_report_s}')
        if (self.threads < 0 or self.pair_buffer < 1 or self.warmup_image_size < 0
                or self.warmup_image_width < 0):
            raise PerceptionError('threads, warmup_image_size and warmup_image_width must be '
                                  '>= 0 and pair_buffer >= 1')
        if self.image_qos not in contract.SUB_QOS_CHOICES:
            raise PerceptionError(f'image_qos must be one of '
                                  f'{", ".join(contract.SUB_QOS_CHOICES)}, got '
                                  f'{self.image_qos!r}')


DOCS = {'checkpoint': checkpoint_help(f'"" = {DEFAULT_CHECKPOINT_NAME}'),
        'device': 'torch device (cpu or cuda)', 'threads': 'torch CPU threads (0 = default)',
        'precision': 'auto (bf16 where native, AMX-BF16, AVX512-BF16 or CUDA, and the model '
                     'large enough to gain), fp32 or bf16',
        'pair_buffer': 'half pairs kept while waiting for the other image',
        'jit': 'frozen TorchScript graph with the members run in parallel (CPU)',
        'fold': 'run a folded copy of the ensemble: batch norms folded into the '
                'convolutions, each member\'s projection into its head (the same function '
                'in fewer operations; false: the checkpoint\'s modules as they are)',
        'warmup_image_size': 'prepare the model for camera images this many pixels high at '
                             'start (0 = on the first frame)',
        'warmup_image_width': 'their width in pixels (0 = square; the long-range rig: 448)',
        'image_qos': 'image subscriptions: sensor_data (best effort, matches any camera '
                     'driver) or reliable (lossless lockstep simulation and replay)',
        'idle_report_s': 'wall time without a processed pair, while images arrive, after '
                         'which a status with the drop counts is published anyway [s]',
        'publish_log': 'latency measurement: write each estimate\'s stamp, the times '
                       'just before and just after its publish() and when its pair '
                       'arrived, was converted, taken and inferred [ns, monotonic clock] '
                       'to this file ("" = off; acc run sets it in lockstep)'}


class PerceptionNode(Node):
    """Adapter between camera messages and the headway estimator."""

    def __init__(self, **kwargs: Any) -> None:
        """Load the model, wire topics and start the inference worker."""
        super().__init__('perception_node', **kwargs)
        self.params = declare_dataclass(self, PerceptionParams, DOCS)
        self.estimator = HeadwayEstimator(self.params.checkpoint or None,
                                          InferenceOptions(self.params.device,
                                                           self.params.threads,
                                                           self.params.precision,
                                                           jit=self.params.jit,
                                                           fold=self.params.fold))
        self.get_logger().info(f'inference path: {self.estimator.path}')
        if self.params.warmup_image_size:
            height = self.params.warmup_image_size
            width = self.params.warmup_image_width or height
            took = self.estimator.warm_up(height, width)
            self.get_logger().info(f'model prepared for {width}x{height} images in {took:.1f} s')
        self.pairer: StereoPairer[Any] = StereoPairer(self.params.pair_buffer)
        self.publish_log = PublishLog(self.params.publish_log, 'estimate',
                                      self.get_logger().warning)
        self.rejections = Counter(self.get_logger())
        self.stats = PairStats(self.estimator.range, str(self.estimator.path))
        self.last_latency_s = float('nan')
        for topic, side in ((contract.LEFT_IMAGE, 'left'), (contract.RIGHT_IMAGE, 'right')):
            self.create_subscription(topic.python_type(), topic.name,
                                     functools.partial(self.on_image, side),
                                     contract.subscription_qos(self.params.image_qos,
                                                               topic.qos).to_rclpy())
        self.headway_pub = self.create_publisher(contract.HEADWAY.python_type(),
                                                 contract.HEADWAY.name,
                                                 contract.HEADWAY.qos.to_rclpy())
        self.members_pub = self.create_publisher(contract.HEADWAY_MEMBERS.python_type(),
                                                 contract.HEADWAY_MEMBERS.name,
                                                 contract.HEADWAY_MEMBERS.qos.to_rclpy())
        self.diag_pub = self.create_publisher(contract.DIAGNOSTICS.python_type(),
                                              contract.DIAGNOSTICS.name,
                                              contract.DIAGNOSTICS.qos.to_rclpy())
        self._images = self._images_at_report = 0
        self._newest_image_ns = 0
        self._last_processed_wall = time.monotonic()
        self._idle_timer = self.create_timer(
            self.params.idle_report_s, self.on_idle_timer,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._matches = MatchReporter(self)
        self.endpoint_audit = EndpointAudit(self, self.diag_pub,
                                            stamp_ns=lambda: self._newest_image_ns)
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name='perception-worker', daemon=True)
        self._worker.start()
        self.get_logger().info(f'ensemble {",".join(self.estimator.names)} at '
                               f'{self.estimator.manifest["image_size"]} px ready')

    def on_image(self, side: str, msg: Any) -> None:
        """Convert and buffer one image (bad images are rejected and counted)."""
        received = self.publish_log.clock()
        try:
            rgb = convert.image_to_rgb(msg)
        except ContractError as exc:
            self.rejections.reject(f'{side}_image', str(exc))
            return
        stamp_ns = convert.stamp_to_ns(msg.header.stamp)
        self._images += 1
        self._newest_image_ns = max(self._newest_image_ns, stamp_ns)
        if self.publish_log.enabled and stamp_ns > self.pairer.newest_taken_ns:
            # before add(): once the pair is complete the worker may take and publish it at
            # once. The second image of a stamp overwrites the first's marks: it completed
            # the pair
            self.publish_log.mark(stamp_ns, 'received', received)
            self.publish_log.mark(stamp_ns, 'converted', self.publish_log.clock())
        if not self.pairer.add(side, stamp_ns, rgb):
            self.rejections.reject('stale_image', f'{side} image stamped {stamp_ns} ns, at or '
                                   f'before the newest processed pair '
                                   f'({self.pairer.newest_taken_ns} ns): dropped (a camera '
                                   'clock that restarted?)')

    def _drop_counts(self) -> dict[str, int]:
        return {'skipped_pairs': self.pairer.skipped, 'unpaired_frames': self.pairer.unpaired,
                'stale_frames': self.pairer.stale, 'rejected_inputs': self.rejections.total}

    def on_idle_timer(self) -> None:
        """With images arriving but no pair processed for ``idle_report_s``, publish a
        WARN status saying why (the counts of every kind of drop), stamped with the
        newest image's stamp so a recording's time line stays the camera's."""
        try:
            quiet = time.monotonic() - self._last_processed_wall
            if self._images == self._images_at_report or quiet < self.params.idle_report_s:
                return
            self._images_at_report = self._images
            counts = self._drop_counts()
            msg = contract.DIAGNOSTICS.python_type()()
            convert.set_stamp(msg.header, self._newest_image_ns)
            msg.status = [diagnostic_status(
                contract.DIAG_PERCEPTION, 1,
                f'no pair processed for {quiet:.1f} s while images arrive', {
                    'processed_pairs': self.stats.processed, 'images_received': self._images,
                    **counts})]
            self.diag_pub.publish(msg)
        except Exception as exc:  # noqa: BLE001 - a timer callback must never raise
            self.rejections.reject('idle_report_internal_error', f'{type(exc).__name__}: {exc}')

    def _work(self) -> None:
        while not self._stop.is_set():
            pair = self.pairer.take(timeout_s=0.2)
            if pair is None:
                continue
            log = self.publish_log
            try:
                log.mark(pair.stamp_ns, 'taken', log.clock())
                if pair.left.shape != pair.right.shape:
                    raise PerceptionError(f'left {pair.left.shape} and right '
                                          f'{pair.right.shape} differ in size')
                est = self.estimator.estimate(pair.left, pair.right)
                log.mark(pair.stamp_ns, 'inferred', log.clock())
                self._publish(pair.stamp_ns, est)
            except (PerceptionError, ContractError) as exc:
                self.rejections.reject('pair', str(exc))
            except Exception as exc:  # noqa: BLE001 - the worker must survive anything
                if self._stop.is_set():
                    return
                self.rejections.reject('inference', f'{type(exc).__name__}: {exc}')

    def _publish(self, stamp_ns: int, est: PairEstimate) -> None:
        headway, members = estimate_messages(stamp_ns, est, self.estimator.names)
        called = self.publish_log.clock()
        self.headway_pub.publish(headway)
        returned = self.publish_log.clock()
        self.members_pub.publish(members)
        self.last_latency_s = est.latency_s
        self.stats.add(est)
        self._last_processed_wall = time.monotonic()
        self.diag_pub.publish(self.stats.diagnostics(
            stamp_ns, est, skipped=self.pairer.skipped, unpaired=self.pairer.unpaired,
            rejected=self.rejections.total, stale=self.pairer.stale))
        self.publish_log.note(stamp_ns, called, returned)

    def close(self) -> None:
        """Stop the worker thread."""
        self._stop.set()
        self.pairer.wake()
        self._worker.join(timeout=5.0)
        self.publish_log.close()


def main(args: list[str] | None = None) -> NoReturn:
    """Run the perception node."""
    run_node(PerceptionNode, 'Deep-ensemble stereo headway estimator (publishes '
                             '/perception/headway with its variance).', args)


if __name__ == '__main__':
    main()
