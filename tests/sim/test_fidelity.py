"""Fidelity probes (paper failure mode C): twist put in by the wrist makes loops that survive dangling and lying
on the table; an untwisted stretch makes none. `sgtm sim probe` prints the full table, on the default cable."""

import json

import pytest

from server.sim import probes
from server.sim.cable import CableConfig
from server.sim.world import WorldConfig

# The probe on 27 mm edges (101 vertices) instead of 13.5 mm: a third of the time (41 s and 21 s against 117 s
# and 56 s on this host), and on seed 0 the same behaviour as the default cable (6 turns: 11 % of the laid twist
# retained against 9 %, one crossing after the table, loops persist; 0 turns: none).
COARSE = WorldConfig(cable=CableConfig(n_vertices=101))


@pytest.mark.slow
@pytest.mark.parametrize("turns", [6.0, 0.0])
def test_twisted_loops_persist_after_the_table_and_untwisted_cable_has_none(turns, record_property, capsys):
    """Two cases run apart, so the suite's workers share them."""
    r = probes.twisted_loop(turns=turns, seed=0, cfg=COARSE)
    record_property(f"twisted_loop_probe_{r.turns:g}", json.dumps(r.to_dict()))
    with capsys.disabled():
        print(f"\n[fidelity] twisted-loop probe (paper failure mode C): {r.to_dict()}")
    if turns:
        assert r.loops_persist and r.loops_persist_after_table
        assert r.twist_retained_on_table is not None and r.twist_retained_on_table > 0.0
    else:
        assert not r.loops_persist and not r.loops_persist_after_table
        assert r.twist_retained_on_table is None  # nothing was stored to retain
