"""The layers depend one way: learning/ is pure, sim/ knows nothing of learners, studies or the network."""

import subprocess
import sys

import pytest


def _modules_after_import(module: str) -> set[str]:
    code = f"import sys, {module}; print('\\n'.join(sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def test_learning_loads_no_simulator_viewer_or_web_framework():
    loaded = _modules_after_import("learning")
    assert not {"mujoco", "viser", "fastapi"} & loaded


@pytest.mark.parametrize("module", ["learning.kinematics"])
def test_learning_modules_stay_pure(module):
    loaded = _modules_after_import(module)
    assert not {"mujoco", "viser", "fastapi", "sim", "studies", "server"} & loaded


def test_sim_imports_no_upper_layer():
    loaded = _modules_after_import("sim.world")
    assert not {"learning", "studies", "server", "viser", "fastapi"} & {m.split(".")[0] for m in loaded}
