"""The settled-state cache: keys that change with everything a settled state depends on, and nothing else."""
from __future__ import annotations

import numpy as np
import pytest

from cvt_sim import cache
from cvt_sim.model import ChainState, Inputs
from cvt_sim.params import load_config
from cvt_sim.steplimit import StepLimit


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("CVT_SIM_CACHE_DIR", str(tmp_path / "c"))
    return tmp_path / "c"


def _entry(n=3):
    from cvt_sim.kernel import layout as L
    st = ChainState(n, np.linspace(0, 1, L.state_size(n)), np.arange(n), t=0.25, steps=7)
    u = Inputs()
    u.primary_pressure_Pa = 1.5e6
    lim = StepLimit(omega_max_rad_per_s=1e5, zeta_at_max=0.1, dt_limit_s={"semi_implicit": 2e-6}, safety=0.8)
    return st, u, lim


def test_the_key_follows_the_configuration_the_overrides_the_ratio_and_the_code(monkeypatch):
    cfg = load_config("physical_involute")
    k = cache.settled_key(cfg)
    assert cache.settled_key(load_config("physical_involute")) == k                 # same inputs, same key
    assert cache.settled_key(cfg, ratio=1.2) != k
    other = cfg.with_overrides({"friction.mu_dynamic": float(np.nextafter(cfg.friction.mu_dynamic, 0.0))})
    assert cache.settled_key(other) != k                                             # the last bits count
    monkeypatch.setattr(cache, "_code_digest", "another version of the model's code")
    assert cache.settled_key(cfg) != k


def test_an_entry_comes_back_bit_for_bit(cache_dir):
    st, u, lim = _entry()
    assert cache.store_settled("k1", st, u, lim).parent == cache_dir
    st2, u2, lim2 = cache.load_settled("k1")
    assert st2.y.tobytes() == st.y.tobytes() and np.array_equal(st2.mode, st.mode)
    assert (st2.t, st2.steps, st2.n) == (st.t, st.steps, st.n)
    assert u2.u.tobytes() == u.u.tobytes() and lim2 == lim


def test_a_missing_or_damaged_entry_is_a_miss(cache_dir):
    assert cache.load_settled("nothing") is None
    st, u, lim = _entry()
    p = cache.store_settled("k2", st, u, lim)
    p.write_bytes(p.read_bytes()[:50])
    assert cache.load_settled("k2") is None


def test_off_disables_it_and_the_default_is_the_user_cache_never_the_working_directory(monkeypatch, tmp_path):
    monkeypatch.setenv("CVT_SIM_CACHE_DIR", "off")
    st, u, lim = _entry()
    assert cache.store_settled("k3", st, u, lim) is None and cache.load_settled("k3") is None
    monkeypatch.delenv("CVT_SIM_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "cvt_sim"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache.cache_dir().parts[-2:] == (".cache", "cvt_sim")
