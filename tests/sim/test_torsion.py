"""Spin friction on the rod's twist joints: each contact resists its edge spinning with μ·N·r."""

import numpy as np
import pytest

from server.sim.world import World


def test_a_cable_lying_on_the_table_resists_spinning_by_its_weight():
    w = World()
    w.settle(1.0)
    c = w.cfg.cable
    edge_weight = c.mass_kg / (c.n_vertices - 1) * 9.81
    # Cable on the foam-free table: μ = max(cable 0.3, table 0.6) = 0.6, N = the edge's weight, r = 2.5 mm.
    expected = 0.6 * edge_weight * c.radius_m
    lying = np.median(w.torsion.torque[2:-2])
    assert lying == pytest.approx(expected, rel=0.3)
    assert (w.model.dof_frictionloss[w.cable.twist_dof_adr] == w.torsion.torque).all()
    # The flat USB-A housing on the table resists rolling by its weight times half its width.
    usb = c.connectors[0]
    assert w.torsion.torque[0] >= usb.mass_kg * 9.81 * usb.housing_width_m / 2 - 1e-12


def test_restore_brings_back_the_spin_friction():
    w = World()
    w.settle(0.5)
    s = w.save_state()
    before = w.torsion.torque.copy()
    w.advance(0.5)
    w.model.dof_frictionloss[w.cable.twist_dof_adr] = 0.0
    w.restore_state(s)
    np.testing.assert_array_equal(w.model.dof_frictionloss[w.cable.twist_dof_adr], before)
