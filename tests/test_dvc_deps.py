"""Every dvc.yaml stage lists exactly the project's Python files its command imports.

A stage whose code dependency is missing is not rerun when that code changes (its outputs go
stale silently); one that lists a file it never imports is rerun, and its lock goes stale, for
nothing. The imports are read from the source (also those inside functions), transitively,
from the stage's ``python -m stages.<name>`` entry point.
"""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "sim_collect", "stages")


def _module_file(name: str) -> Path | None:
    path = ROOT.joinpath(*name.split("."))
    if path.with_suffix(".py").is_file():
        return path.with_suffix(".py")
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    return None


def _with_parents(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts) + 1)}


def _imported_modules(path: Path, module: str) -> set[str]:
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join([*base, *([node.module] if node.module else [])])
            else:
                name = node.module or ""
            found.add(name)
            found |= {f"{name}.{alias.name}" for alias in node.names}
    return {
        parent
        for name in found
        if name.split(".")[0] in PACKAGES
        for parent in _with_parents(name)
        if _module_file(parent) is not None
    }


@cache
def code_dependencies(entry: str) -> frozenset[str]:
    """Repo-relative files of every project module ``entry`` imports, transitively."""
    pending, seen = [entry, *_with_parents(entry)], set()
    while pending:
        module = pending.pop()
        if module in seen:
            continue
        seen.add(module)
        pending.extend(_imported_modules(_module_file(module), module) - seen)
    return frozenset(str(_module_file(m).relative_to(ROOT)) for m in seen)


def _stages() -> dict[str, dict]:
    return yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]


def _listed_code(deps: list[str]) -> set[str]:
    """The listed .py files, with a listed package folder expanded to its files."""
    files = set()
    for dep in deps:
        path = ROOT / dep
        if dep.endswith(".py"):
            files.add(dep)
        elif dep.split("/")[0] in PACKAGES and path.is_dir():
            files |= {str(p.relative_to(ROOT)) for p in path.rglob("*.py")}
    return files


@pytest.mark.parametrize("name", sorted(_stages()))
def test_a_stage_lists_the_code_it_imports_and_nothing_else(name: str) -> None:
    stage = _stages()[name]
    entry = re.search(r"python -m (stages\.\w+)", stage["cmd"]).group(1)
    listed, imported = _listed_code(stage["deps"]), code_dependencies(entry)
    assert not imported - listed, f"{name} misses {sorted(imported - listed)}"
    if not any(Path(ROOT / d).is_dir() and d in PACKAGES for d in stage["deps"]):
        assert not listed - imported, f"{name} lists {sorted(listed - imported)}, never imported"
