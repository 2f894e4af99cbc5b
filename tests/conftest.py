"""Shared fixtures: isolated ROS domains and process cleanup for every test."""

from __future__ import annotations

import os
import random
from collections.abc import Iterator

import pytest


@pytest.fixture()
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """Give the test its own ROS_DOMAIN_ID (and localhost-only discovery)."""
    domain = random.Random(os.getpid() ^ id(monkeypatch)).randint(100, 200)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    yield domain


@pytest.fixture()
def rclpy_context(ros_domain: int) -> Iterator[object]:
    """An initialised rclpy context on the test's own domain, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
