"""Energy conservation of the undamped, frictionless 75-element chain (validation-targets.md, Conservation)."""
from __future__ import annotations

import pytest

from cvt_sim.validation import conservation

# The run is a chain, not a quiet fixture: at 1:1 the settled chain wraps ~2 x 19 pins; at
# least 30 must stay in contact throughout (measured 38-42), so the Hertz-series contacts and
# the involute joints on the arcs are part of what is conserved.
MIN_PINS_IN_CONTACT = 30
# Semi-implicit Euler's plain energy oscillates by O(omega h) (~1e-2 measured at half the limit);
# the modified energy must be a much better invariant than that, or the check says nothing.
PLAIN_OVER_MODIFIED_MIN = 10.0


@pytest.fixture(scope="module")
def details():
    checks, diag = conservation.run_details()
    return {c.quantity: c for c in checks}, diag


@pytest.mark.slow
@pytest.mark.parametrize("quantity", ["rk4_energy_rel_excursion", "semi_implicit_modified_energy_rel_excursion",
                                      "semi_implicit_modified_energy_rel_drift"])
def test_conservation(details, quantity):
    c = details[0][quantity]
    assert c.passed, f"{quantity} = {c.measured:.3g} > {c.tolerance:.3g} ({c.note})"


@pytest.mark.slow
def test_chain_is_exercised(details):
    """Pins stay in contact in both runs, the chain has energy, and the plain energy does move."""
    d = details[1]
    assert d["rk4_contacts_min"] >= MIN_PINS_IN_CONTACT, d
    assert d["si_contacts_min"] >= MIN_PINS_IN_CONTACT, d
    assert d["rk4_E0_J"] > 0 and d["si_E0_J"] > 0
    assert d["si_plain_energy_rel_excursion"] >= PLAIN_OVER_MODIFIED_MIN * d["si_modified_energy_rel_excursion"], d
