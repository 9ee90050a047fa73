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
