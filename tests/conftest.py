"""Shared set-up: messages decoded in tests are checked against the registry, as the nodes check them; the
``topo`` fixture (an in-process Zenoh topology, :class:`agent.nodes.harness.Topology`), whose tests are marked
``zenoh``. Markers (pyproject.toml): ``slow`` (a second or more: ``pytest -m "not slow"`` is the fast loop) and
``zenoh`` (sessions or nodes)."""

import importlib
import os

import pytest

from agent.envs import register, unregister
from agent.envs.registry import MODULES_VAR, RegistryValidator
from agent.nodes.harness import Topology
from schemas.params import install_validator

install_validator(RegistryValidator())


@pytest.fixture
def topo():
    """A listening session plus peers on a free 127.0.0.1 port, every node and session closed at the end."""
    t = Topology()
    yield t
    t.close()


def pytest_collection_modifyitems(items: list) -> None:
    """A test that uses the ``topo`` fixture opens Zenoh sessions: mark it ``zenoh``."""
    for item in items:
        if "topo" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.zenoh)


@pytest.fixture(scope="module")
def user_envs():
    """tests/user_envs.py imported and its specs registered for one test module; afterwards the specs and the
    variable that spawned processes read are forgotten (other tests' subprocesses must not look for them)."""
    before = os.environ.get(MODULES_VAR)
    mod = importlib.import_module("user_envs")
    for spec in mod.SPECS:
        register(spec, replace=True, module="user_envs")
    assert "user_envs" in os.environ[MODULES_VAR].split(",")
    yield mod
    for spec in mod.SPECS:
        unregister(spec.name)
    if before is None:
        os.environ.pop(MODULES_VAR, None)
    else:
        os.environ[MODULES_VAR] = before
