"""recorder_node as a process: SIGTERM closes the bag with everything received."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from acc_msgs_py import contract, convert
from acc_msgs_py.bag import BagReader
from acc_sim.peers import MatchReports


def test_sigterm_closes_the_bag(tmp_path: Path, ros_domain: int) -> None:
    """Messages received before SIGTERM are all in a closed, complete bag."""
    out = tmp_path / 'rec'
    exe = Path(sys.executable).parent / 'recorder_node'
    proc = subprocess.Popen([str(exe), '--ros-args', '-p', f'output:={out}'],
                            env={**os.environ, 'ROS_DOMAIN_ID': str(ros_domain)},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = rclpy.create_node('test_pub', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)      # receives the match reports
    executor.add_node(node)
    try:
        pub = node.create_publisher(contract.HEADWAY.python_type(), contract.HEADWAY.name,
                                    contract.HEADWAY.qos.to_rclpy())
        # both sides matched: this publisher sees the recorder, and the recorder reports
        # (on contract.MATCHES) that it sees this publisher. A DDS connection's two ends
        # match on their own, and a sample sent before the recorder's end had matched
        # was not delivered (CI once lost the first of the 25)
        reports = MatchReports(node)
        key = f'{contract.MATCH_WRITERS}{contract.HEADWAY.name}'

        def matched() -> bool:
            seen = reports.get('recorder_node') or {}
            return pub.get_subscription_count() >= 1 and seen.get(key, 0) >= 1

        end = time.monotonic() + 60
        while not matched() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert matched() and pub.get_subscription_count() == 1
        for k in range(25):
            pub.publish(convert.headway_to_msg(convert.HeadwayEstimate(k * 1000, 10.0 + k, 0.5)))
            time.sleep(0.01)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    reader = BagReader(out)
    assert not reader.truncated
    stamps = [s for _t, s, _m in reader.messages()]
    assert stamps == [k * 1000 for k in range(25)]
    qos = reader.topics[contract.HEADWAY.name]
    assert qos.count == 25
