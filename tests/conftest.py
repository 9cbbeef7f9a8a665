import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def renderer():
    from roep.env import TabletopRenderer

    return TabletopRenderer(256)


@pytest.fixture(scope="session")
def small_renderer():
    from roep.env import TabletopRenderer

    return TabletopRenderer(32)


def run_cli(*args, env=None, timeout=120):
    """Run `python args...` from the project root; returns the CompletedProcess."""
    full_env = {**os.environ, **(env or {})}
    return subprocess.run([sys.executable, *args], cwd=ROOT, env=full_env, capture_output=True, text=True,
                          timeout=timeout)
