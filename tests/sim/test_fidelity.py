"""Fidelity probes (paper failure mode C): twist put in by the wrist makes loops that survive dangling and lying
on the table; an untwisted stretch makes none. `sgtm sim probe` prints the full table."""

import json

import pytest

from server.sim import probes


@pytest.mark.slow
def test_twisted_loops_persist_after_the_table_and_untwisted_cable_has_none(record_property, capsys):
    twisted = probes.twisted_loop(turns=6.0, seed=0)
    plain = probes.twisted_loop(turns=0.0, seed=0)
    for r in (twisted, plain):
        record_property(f"twisted_loop_probe_{r.turns:g}", json.dumps(r.to_dict()))
        with capsys.disabled():
            print(f"\n[fidelity] twisted-loop probe (paper failure mode C): {r.to_dict()}")
    assert twisted.loops_persist and twisted.loops_persist_after_table
    assert twisted.twist_retained_on_table is not None and twisted.twist_retained_on_table > 0.0
    assert not plain.loops_persist and not plain.loops_persist_after_table
    assert plain.twist_retained_on_table is None  # nothing was stored to retain
