"""The stages of the DVC graph and their dependencies, derived so they cannot drift.

A :class:`Stage` is ``python -m stages.<entry> ARGS`` with the data it reads, its params
sections and what it writes; :mod:`stages.chains` lists them per skill and
:mod:`stages.graph` writes ``dvc.yaml`` from them. The dependencies are derived:

* code: every project module the entry point imports, transitively, also inside functions
  (:func:`code_dependencies`), and nothing else;
* data: the inputs named in the command, plus every ``data/...`` path the stage's params
  sections name (a collection round's model comes from its params).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from sim_collect.tasks import task_modules

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "sim_collect", "stages")
"""The project's packages: the code dependencies are their modules."""
PARAMS = "params.yaml"
EXCLUSIONS = "data/exclusions.json"
"""The dataset viewer's exclusion list (:mod:`pipeline.exclusions`): every label stage reads it."""


# --- code dependencies ---------------------------------------------------------------------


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
    """Project modules (and their packages) that ``path`` imports anywhere in its code."""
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
def code_dependencies(entry: str) -> tuple[str, ...]:
    """Repo-relative files of every project module ``entry`` imports, transitively, sorted."""
    pending, seen = [entry, *_with_parents(entry)], set()
    while pending:
        module = pending.pop()
        if module in seen:
            continue
        seen.add(module)
        path = _module_file(module)
        if path is None:
            raise ValueError(f"no module {module!r} under {ROOT}")
        pending.extend(_imported_modules(path, module) - seen)
    return tuple(sorted(str(_module_file(m).relative_to(ROOT)) for m in seen))


def params_data_paths(value: object) -> list[str]:
    """Every ``data/...`` string inside a params section (nested lists and mappings too)."""
    if isinstance(value, dict):
        return [p for v in value.values() for p in params_data_paths(v)]
    if isinstance(value, list):
        return [p for v in value for p in params_data_paths(v)]
    return [value] if isinstance(value, str) and value.startswith("data/") else []


# --- stages -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Stage:
    """One DVC stage: ``python -m stages.<entry> <args>``.

    ``inputs`` are the data it reads (paths), ``outs`` the cached outputs; ``reports``,
    ``metrics`` and ``plots`` are uncached outputs committed to git.
    """

    name: str
    entry: str
    args: str
    inputs: tuple[str, ...] = ()
    params: tuple[str, ...] = ()
    outs: tuple[str, ...] = ()
    reports: tuple[str, ...] = ()
    metrics: tuple[str, ...] = ()
    plots: tuple[str, ...] = ()

    @property
    def cmd(self) -> str:
        """Through :mod:`stages.timed`, which writes the stage's time file."""
        return f"python -m stages.timed {self.name} {self.entry} {self.args}"

    def deps(self, params: dict) -> list[str]:
        """Data inputs, the data its params name, then its code, without repeats. A
        collection also depends on its task's own modules (:func:`sim_collect.tasks.task_modules`,
        imported by name when the task runs), and on no other task's."""
        named = [p for section in self.params for p in params_data_paths(params[section])]
        entries = [f"stages.{self.entry}"]
        if self.entry == "collect":
            entries += task_modules(params[self.params[0]].get("task", "grasp"))
        code = sorted({f for entry in entries for f in code_dependencies(entry)})
        return list(dict.fromkeys([*self.inputs, *named, *code]))


@dataclass(frozen=True)
class Chain:
    """Stages of one skill, with the comment that explains them in ``dvc.yaml``."""

    comment: str
    stages: list[Stage] = field(default_factory=list)


def params_args(section: str) -> str:
    return f"--params {PARAMS} --section {section}"


def collect(section: str, raw: str) -> Stage:
    """A collection round of the params section of its name (policy, model, cell)."""
    metrics = f"data/metrics/{section}.json"
    return Stage(
        section,
        "collect",
        f"{params_args(section)} --out {raw} --metrics {metrics}",
        params=(section,),
        outs=(raw,),
        metrics=(metrics,),
    )


def convert(name: str, raws: Iterable[str], tuples: str) -> Stage:
    raws = tuple(raws)
    report = f"data/metrics/{name}.json"
    return Stage(
        name,
        "convert",
        f"--params {PARAMS} --raw {' '.join(raws)} --out {tuples} --report {report} -q",
        inputs=raws,
        params=("convert",),
        outs=(tuples,),
        metrics=(report,),
    )


def label(name: str, kind: str, tuples: str, out: str, grasp_model: str | None = None) -> Stage:
    """``kind``: grasp, shift (needs the grasp model), contrastive, hindsight."""
    model = f" --grasp-model {grasp_model}" if grasp_model else ""
    return Stage(
        name,
        f"label_{kind}",
        f"--params {PARAMS} --tuples {tuples}{model} --exclusions {EXCLUSIONS} --out {out}",
        inputs=(tuples, *([grasp_model] if grasp_model else []), EXCLUSIONS),
        params=(f"label_{kind}",),
        outs=(out,),
    )


def train_grasp(name: str, section: str, sources: Sequence[tuple[str, str]], out: str) -> Stage:
    """``sources``: ``(tuples, labels)`` pairs trained on as one dataset, in this order."""
    pairs = " ".join(f"--tuples {tuples} --labels {labels}" for tuples, labels in sources)
    return Stage(
        name,
        "train_grasp",
        f"{params_args(section)} {pairs} --out {out}",
        inputs=tuple(path for pair in sources for path in pair),
        params=(section,),
        outs=(out,),
    )


def label_actor_critic(name: str, section: str, tuples: str, out: str) -> Stage:
    return Stage(
        name,
        "label_actor_critic",
        f"{params_args(section)} --tuples {tuples} --exclusions {EXCLUSIONS} --out {out}",
        inputs=(tuples, EXCLUSIONS),
        params=(section,),
        outs=(out,),
    )


def train_actor_critic(name: str, section: str, tuples: str, labels: str, out: str) -> Stage:
    return Stage(
        name,
        "train_actor_critic",
        f"{params_args(section)} --tuples {tuples} --labels {labels} --out {out}",
        inputs=(tuples, labels),
        params=(section,),
        outs=(out,),
    )


def export(
    name: str, train: str, model: str, entry: str = "export", calibration: str | None = None
) -> Stage:
    """``calibration``: a tuples file whose logged scenes calibrate the int8 graph."""
    if calibration is None:
        return Stage(name, entry, f"--model {train} --out {model}", inputs=(train,), outs=(model,))
    return Stage(
        name,
        entry,
        f"--model {train} --out {model} --calibration {calibration}",
        inputs=(train, calibration),
        outs=(model,),
    )


def report_outputs(folder: str, plots: Iterable[str] = ()) -> dict:
    return {
        "reports": (f"{folder}/report.md",),
        "metrics": (f"{folder}/metrics.json",),
        "plots": tuple(f"{folder}/{p}" for p in plots),
    }
