"""Shared fixtures: settled simulators are expensive-ish (wrap + settle + step limit), so cache them per session."""
from __future__ import annotations

import functools

import pytest

from cvt_sim.params import load_config
from cvt_sim.simulate import settle


@functools.lru_cache(maxsize=None)
def _settled(name: str):
    cfg = load_config(name)
    return cfg, settle(cfg)


@pytest.fixture(scope="session")
def settled_physical():
    return _settled("physical_involute")


@pytest.fixture(scope="session")
def settled_thesis():
    return _settled("thesis_involute")
