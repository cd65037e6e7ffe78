"""Imports run one way, from the tools down to the robot (read from the source with ``ast``).

    robot  <-  control  <-  envs  <-  policy, viz, rl  <-  train/, eval/, bench/ (scripts)

``control/`` is plain math (no MuJoCo); the scripts import only the package, never each other,
and nothing touches ``sys.path``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "tulip_gym"
SCRIPT_DIRS = ("train", "eval", "bench")

#: what each layer of the package may import from the package
ALLOWED = {
    "robot": {"robot"},
    "control": {"robot", "control"},
    "envs": {"robot", "control", "envs"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def _modules(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_package_layers_import_downwards_only(layer: str) -> None:
    bad = []
    for path in _modules(PACKAGE / layer):
        for name in _imports(path):
            parts = name.split(".")
            if parts[0] == "tulip_gym" and len(parts) > 1 and parts[1] not in ALLOWED[layer]:
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, bad


def test_control_has_no_simulator() -> None:
    bad = [f"{p.relative_to(ROOT)}" for p in _modules(PACKAGE / "control")
           if any(n.split(".")[0] == "mujoco" for n in _imports(p))]
    assert not bad, f"control/ must not import MuJoCo: {bad}"


def test_scripts_import_only_the_package() -> None:
    bad = []
    for d in SCRIPT_DIRS:
        for path in _modules(ROOT / d):
            for name in _imports(path):
                if name.split(".")[0] in SCRIPT_DIRS:
                    bad.append(f"{path.relative_to(ROOT)} imports {name}")
            if "sys.path" in path.read_text():
                bad.append(f"{path.relative_to(ROOT)} touches sys.path")
    assert not bad, bad


def test_nothing_touches_sys_path() -> None:
    paths = _modules(PACKAGE) + _modules(ROOT / "tests") + [p for p in [ROOT / "conftest.py"] if p.is_file()]
    bad = [str(p.relative_to(ROOT)) for p in paths
           if p.name != "test_layers.py" and "sys.path.insert" in p.read_text()]
    assert not bad, bad
