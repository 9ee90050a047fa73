"""Telemetry fixtures: Rerun analytics off in a private config dir, a settled state saved once per session."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from cvt_sim.params import load_config
from cvt_sim.simulate import Simulator

RERUN = Path(sys.executable).with_name("rerun")      # the venv's wrapper around the viewer/CLI binary


@pytest.fixture(scope="session")
def rerun_env(tmp_path_factory):
    """Environment for child processes: no Rerun analytics (private XDG_CONFIG_HOME with analytics disabled)."""
    env = dict(os.environ)
    env["XDG_CONFIG_HOME"] = str(tmp_path_factory.mktemp("xdg"))
    if RERUN.exists():
        subprocess.run([str(RERUN), "analytics", "disable"], env=env, check=True, capture_output=True, timeout=60)
    return env


@pytest.fixture(scope="session")
def verify(rerun_env):
    """``rerun rrd verify FILE``: (exit status, output)."""
    def run(path) -> tuple[int, str]:
        p = subprocess.run([str(RERUN), "rrd", "verify", str(path)], env=rerun_env, capture_output=True, text=True,
                           timeout=120, start_new_session=True)
        return p.returncode, p.stdout + p.stderr
    return run


@pytest.fixture(scope="session")
def thesis_state(tmp_path_factory):
    """A settled thesis_pinned state on disk (``--load-state``): subprocess tests skip the settling."""
    cfg = load_config("thesis_pinned")
    sim = Simulator.from_config(cfg)
    p = tmp_path_factory.mktemp("state") / "thesis_pinned_settled.npz"
    sim.state.save(p, sim.model, sim.inputs)
    return p
