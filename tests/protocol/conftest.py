"""Shared fixtures of the protocol tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from user_modules import write_user_modules  # tests/protocol/user_modules.py


@pytest.fixture(scope="session")
def user_modules_dir(tmp_path_factory) -> Path:
    """A folder holding a user's `mypolicies` and `mydetectors`, importable in this process."""
    folder = tmp_path_factory.mktemp("user_modules")
    write_user_modules(folder)
    sys.path.insert(0, str(folder))
    return folder
