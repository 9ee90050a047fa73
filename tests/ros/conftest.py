"""ROS test tier: isolation of every test session's DDS traffic, and a third-party warning.

``rosidl_generator_py`` (imported when a message's type support is first loaded) imports
``lark``, whose ``import sre_parse, sre_constants`` raises DeprecationWarnings on Python 3.11+; the suite
turns warnings into errors, so that one import is done here with the warning silenced.
"""
from __future__ import annotations

import warnings

import pytest

try:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="module 'sre_.*' is deprecated", category=DeprecationWarning)
        import rosidl_generator_py  # noqa: F401
except ImportError:  # no ROS wheels: the ROS tests skip themselves
    pass

import os  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

# the tier's helpers (rosutil.py) sit beside this file; importlib import mode adds no test dirs to sys.path
sys.path.insert(0, str(Path(__file__).resolve().parent))

from rosutil import random_domain  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def ros_isolation(tmp_path_factory):
    """One random ROS_DOMAIN_ID per test session, localhost discovery, ROS logs in a temp dir, and a
    settled-state cache of the session's own (the first plant settles, the others start warm; nothing
    from the user's cache or left there).

    Set in this process's environment before any rclpy context exists, so the test clients and
    every node process started from here share the domain and nothing else does.
    """
    log_dir = tmp_path_factory.mktemp("ros_log")
    keys = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", "CVT_SIM_CACHE_DIR")
    saved = {k: os.environ.get(k) for k in keys}
    os.environ["ROS_DOMAIN_ID"] = str(random_domain())
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_LOG_DIR"] = str(log_dir)
    os.environ["CVT_SIM_CACHE_DIR"] = str(tmp_path_factory.mktemp("settled_cache"))
    yield log_dir
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
