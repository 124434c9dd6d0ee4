"""Fixtures of the telemetry tests."""
import pytest

from telemetry_synth import free_udp_port


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()
