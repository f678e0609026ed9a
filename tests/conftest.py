"""Suite-wide set-up."""

from __future__ import annotations

import signal

import pytest


def pytest_configure(config: pytest.Config) -> None:
    """Give SIGINT its default disposition when the suite was started as a background job.

    A job started with ``&`` by a non-interactive shell ignores SIGINT, and every process it
    starts inherits that; the services keep an ignored SIGINT ignored, as they should
    (``services.transport.shutdown``), so the tests that stop a service with SIGINT would wait
    for nothing. The tests assume a terminal's disposition (runs in each xdist worker too).
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
