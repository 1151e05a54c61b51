"""The layers depend one way: learning/ is pure, sim/ knows nothing of learners, studies or the network.

The contracts are import-linter's (`.importlinter`, also run by `make lint`); the tests below check what
importing a module actually loads.
"""

import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import learning

ROOT = Path(__file__).resolve().parents[1]
LEARNING_MODULES = sorted(m.name for m in pkgutil.walk_packages(learning.__path__, "learning."))


def _modules_after_import(*modules: str) -> set[str]:
    code = f"import sys, {', '.join(modules)}; print('\\n'.join(sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def _packages(modules: set[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


def test_import_contracts_are_kept():
    lint_imports = Path(sys.executable).with_name("lint-imports")
    assert lint_imports.exists(), f"{lint_imports} is missing: pip install -e '.[dev]' (import-linter)"
    run = subprocess.run([str(lint_imports), "--no-cache", "--no-logo"], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr


def test_learning_loads_no_simulator_viewer_or_web_framework():
    loaded = _modules_after_import("learning")
    assert not {"mujoco", "viser", "fastapi"} & loaded


def test_every_learning_module_stays_pure():
    assert "learning.kinematics" in LEARNING_MODULES and "learning.learner" in LEARNING_MODULES
    loaded = _packages(_modules_after_import(*LEARNING_MODULES))
    assert not {"mujoco", "viser", "fastapi", "starlette", "uvicorn", "sim", "studies", "server", "web"} & loaded


def test_sim_imports_no_upper_layer():
    loaded = _modules_after_import("sim.world")
    assert not {"learning", "studies", "server", "viser", "fastapi"} & _packages(loaded)


@pytest.mark.parametrize("module", ["studies.protocols.protocol", "studies.run.learners"])
def test_protocol_and_learner_registry_load_no_simulator(module):
    """The registries protocol validation reads are imported when a file is validated, not with the module."""
    loaded = _modules_after_import(module)
    assert not {"mujoco", "viser", "fastapi", "studies.participants.profiles"} & loaded
