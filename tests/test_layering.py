"""Who imports whom (DESIGN.md): the offline pipeline never needs the simulator.

A controller deployed beside a real robot imports ``pipeline`` alone; if ``pipeline`` imported
``mujoco``, ``ruckig`` or ``sim_collect`` (even inside a function), it would need the
simulator installed there.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = ("mujoco", "ruckig", "sim_collect")


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize(
    "path", sorted(ROOT.glob("pipeline/**/*.py")), ids=lambda p: str(p.relative_to(ROOT))
)
def test_the_pipeline_never_imports_the_simulator(path: Path):
    bad = sorted(n for n in _imports(path) if n.split(".")[0] in FORBIDDEN)
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
