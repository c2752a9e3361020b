"""``sgtm bench soak`` on a real service for a few seconds: every kind of client was served, nothing answered 5xx,
and the memory and descriptor readings are there."""

from __future__ import annotations

import pytest

from server.bench.soak import SoakConfig, describe, run

pytestmark = pytest.mark.slow


def test_a_short_soak_reports_latency_memory_and_descriptors() -> None:
    cfg = SoakConfig(minutes=0.25, readers=2, streams=1, trial_every_s=600, warmup_s=5, settle_s=2)
    r = run(cfg)
    assert r["server_errors_5xx"] == 0 and not r["transport_failures"]
    assert {"list", "trial", "metrics", "health", "login", "launch", "sse"} <= set(r["by_kind"])
    assert r["by_kind"]["login"]["status"].get(200, 0) >= 1
    assert r["rss_mb"]["baseline"] > 0 and r["fds"]["baseline"] > 0 and r["fds"]["final"] > 0
    assert any("5xx target 0: met" in line for line in describe(r))
