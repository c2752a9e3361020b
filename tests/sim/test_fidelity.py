"""Fidelity probes: reported, not pass/fail (issue #2 §7). Run `sgtm sim probe` for the full table."""

import json

from server.sim import probes


def test_twisted_loop_probe_reports_whether_loops_persist(record_property, capsys):
    result = probes.twisted_loop(turns=6.0)
    record_property("twisted_loop_probe", json.dumps(result.to_dict()))
    with capsys.disabled():
        print(f"\n[fidelity] twisted-loop probe (paper failure mode C): {result.to_dict()}")
    assert result.crossings_dangled >= 0
    assert result.loops_persist == (result.crossings_dangled > 0)
