"""Shared fixtures. Offscreen rendering uses EGL (Mesa) unless the environment says otherwise."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from sim.world import World, WorldConfig  # noqa: E402


@pytest.fixture
def world():
    w = World(WorldConfig(render_cameras=False))
    yield w
    w.close()


@pytest.fixture
def camera_world():
    w = World(WorldConfig(image_width=80, image_height=60))
    yield w
    w.close()


@pytest.fixture(scope="session")
def postgres_server():
    """A throwaway PostgreSQL server, started once per test process (tests/postgres_support.py); it fails,
    never skips, where it cannot start: CI installs Debian's postgresql, so its absence is a setup defect."""
    from postgres_support import start_server

    with start_server() as server:
        yield server


@pytest.fixture
def postgres_url(postgres_server):
    """The URL of a new, empty database on the throwaway server."""
    return postgres_server.create_database()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path):
    """A new, empty study database's URL on each backend the studio supports."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'dyad.db'}"
    return request.getfixturevalue("postgres_url")
