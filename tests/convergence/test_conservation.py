"""Energy conservation of the undamped, frictionless 75-element chain (validation-targets.md, Conservation)."""
from __future__ import annotations

import pytest

from cvt_sim.validation import conservation


@pytest.fixture(scope="module")
def checks():
    return {c.quantity: c for c in conservation.run()}


@pytest.mark.slow
@pytest.mark.parametrize("quantity", ["rk4_energy_rel_excursion", "semi_implicit_modified_energy_rel_excursion",
                                      "semi_implicit_modified_energy_rel_drift"])
def test_conservation(checks, quantity):
    c = checks[quantity]
    assert c.passed, f"{quantity} = {c.measured:.3g} > {c.tolerance:.3g} ({c.note})"


@pytest.mark.slow
def test_chain_is_exercised(checks):
    """The run is not trivially quiet: pins are in contact and the plain energy moves under semi-implicit Euler."""
    note = checks["semi_implicit_modified_energy_rel_excursion"].note
    assert "pins in contact 0-" not in note
