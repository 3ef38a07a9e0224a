"""The DVC graph: ``dvc.yaml`` is written from this module, never edited by hand.

``python -m stages.graph`` writes ``dvc.yaml`` (``--check`` only compares). Each chain below
is a list of :class:`Stage`: its command (``python -m stages.<entry> ARGS``), the data it
reads, its params sections and what it writes. The dependencies are derived, so they cannot
drift from the code:

* code: every project module the entry point imports, transitively, also inside functions
  (:func:`code_dependencies`), and nothing else;
* data: the inputs named in the command, plus every ``data/...`` path the stage's params
  sections name (a collection round's model comes from its params).

Stage names and commands are the contract with ``dvc.lock``: a stage whose name, command,
dependencies, params or outputs change reruns.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import yaml

from sim_collect.tasks import task_modules
from stages.timed import time_file

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "sim_collect", "stages")
"""The project's packages: the code dependencies are their modules."""
PARAMS = "params.yaml"
EXCLUSIONS = "data/exclusions.json"
"""The dataset viewer's exclusion list (:mod:`pipeline.exclusions`): every label stage reads it."""
HEADER = "# Written by `python -m stages.graph` from stages/graph.py: edit that, not this file.\n"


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


def _p(section: str) -> str:
    return f"--params {PARAMS} --section {section}"


def collect(section: str, raw: str) -> Stage:
    """A collection round of the params section of its name (policy, model, cell)."""
    metrics = f"data/metrics/{section}.json"
    return Stage(
        section,
        "collect",
        f"{_p(section)} --out {raw} --metrics {metrics}",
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


def train_grasp(name: str, section: str, tuples: str, labels: str, out: str) -> Stage:
    return Stage(
        name,
        "train_grasp",
        f"{_p(section)} --tuples {tuples} --labels {labels} --out {out}",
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


def _report(folder: str, plots: Iterable[str] = ()) -> dict:
    return {
        "reports": (f"{folder}/report.md",),
        "metrics": (f"{folder}/metrics.json",),
        "plots": tuple(f"{folder}/{p}" for p in plots),
    }


# --- the chains (thesis sections 4.1, 5.1.3, 5.4, 5.5, 6.6) ----------------------------------

GRASP_ROUNDS = 4


def grasp_rounds(tag: str = "") -> tuple[list[Stage], str, str]:
    """The self-supervised grasp rounds of a chain: ``(stages, last tuples, last labels)``.

    ``tag`` names a variant's data beside the planar chain's (``"6dof"``: ``collect_6dof_r0``,
    ``data/raw/6dof_r0``, ``data/models/grasp_6dof``); empty for the planar chain."""
    infix, suffix = (f"{tag}_", f"_{tag}") if tag else ("", "")
    stages, raws = [], []
    for r in range(GRASP_ROUNDS):
        raws.append(f"data/raw/{infix}r{r}")
        tuples, labels, train = (
            f"data/tuples/{infix}r{r}.parquet",
            f"data/labels/grasp{suffix}_r{r}.parquet",
            f"data/train/grasp{suffix}_r{r}",
        )
        last = r == GRASP_ROUNDS - 1
        stages += [
            collect(f"collect_{infix}r{r}", raws[-1]),
            convert(f"convert_{infix}r{r}", raws, tuples),
            label(f"label_grasp{suffix}_r{r}", "grasp", tuples, labels),
            train_grasp(f"train_grasp{suffix}_r{r}", "train_grasp", tuples, labels, train),
            export(
                f"export{suffix}" if last else f"export{suffix}_r{r}",
                train,
                f"data/models/grasp{suffix}" if last else f"data/models/grasp{suffix}_r{r}",
                calibration=tuples,
            ),
        ]
    return stages, tuples, labels


def grasp_chain() -> Chain:
    stages, tuples, labels = grasp_rounds()
    rounds = " ".join(
        f"data/metrics/collect_r{r}.json:data/train/grasp_r{r}" for r in range(GRASP_ROUNDS)
    )
    last_tuples, last_labels = tuples, labels
    stages.append(
        Stage(
            "evaluate_grasp",
            "evaluate_grasp",
            f"--params {PARAMS} --model data/models/grasp --out data/reports/grasp "
            f"--rounds {rounds} --tuples {last_tuples} --labels {last_labels}",
            inputs=(
                last_tuples,
                last_labels,
                "data/models/grasp",
                *(f"data/train/grasp_r{r}" for r in range(GRASP_ROUNDS)),
                *(f"data/metrics/collect_r{r}.json" for r in range(GRASP_ROUNDS)),
            ),
            params=("evaluate_grasp",),
            **_report("data/reports/grasp", ("heatmaps.png", "resolution.png", "dataset_size.png")),
        )
    )
    return Chain(
        "The self-supervised loop (thesis sections 4.1, 5.1.3) unrolled into rounds:\n"
        "round 0 collects at random; round N collects with the model exported in round N-1, "
        "then\nconverts, labels and retrains on everything collected so far. The last round's "
        "model is\nexported to data/models/grasp and evaluated in closed loop.",
        stages,
    )


def six_dof_chain() -> Chain:
    stages, tuples, _ = grasp_rounds("6dof")
    stages.append(
        Stage(
            "evaluate_6dof",
            "evaluate_6dof",
            f"--params {PARAMS} --model data/models/grasp_6dof --planar-model data/models/grasp "
            f"--tuples {tuples} --out data/reports/six_dof",
            inputs=("data/models/grasp_6dof", "data/models/grasp", tuples),
            params=("evaluate_6dof",),
            **_report("data/reports/six_dof", ("tilt_histograms.png",)),
        )
    )
    return Chain(
        "6-DoF grasping with model-based adaptive primitives (section 5.2): the same rounds in "
        "the cell\nwith lateral hinges, every grasp the planar choice completed by the lateral "
        "controller\n(5.2.2, 5.2.3), so the planar network learns the rewards of adapted grasps; "
        "evaluated\nagainst the planar model, with normal and short fingers (Table 5.2).",
        stages,
    )


GRASP_SHIFT_ROUNDS = 3
SHIFT_ROUNDS = 2


def shift_chain() -> Chain:
    stages = []
    raws = [f"data/raw/r{r}" for r in range(GRASP_ROUNDS)]
    for r in range(GRASP_SHIFT_ROUNDS):
        raws.append(f"data/raw/grasp_shift_r{r}")
        stages.append(collect(f"collect_grasp_shift_r{r}", raws[-1]))
        last = r == GRASP_SHIFT_ROUNDS - 1
        suffix = "" if last else f"_r{r}"
        tuples, labels = (
            f"data/tuples/grasp_shift{suffix}.parquet",
            f"data/labels/grasp_shift{suffix}.parquet",
        )
        train, model = f"data/train/grasp_shift{suffix}", f"data/models/grasp_shift{suffix}"
        section = "train_grasp_shift_final" if last else "train_grasp_shift"
        stages += [
            convert(f"convert_grasp_shift{suffix}", raws, tuples),
            label(f"label_grasp_shift{suffix}", "grasp", tuples, labels),
            train_grasp(f"train_grasp_shift{suffix}", section, tuples, labels, train),
            export(f"export_grasp_shift{suffix}", train, model, calibration=tuples),
        ]
    grasp_model = "data/models/grasp_shift"
    raws = []
    for r in range(SHIFT_ROUNDS):
        raws.append(f"data/raw/shift_r{r}")
        tuples, labels = f"data/tuples/shift_r{r}.parquet", f"data/labels/shift_r{r}.parquet"
        train = f"data/train/shift_r{r}"
        last = r == SHIFT_ROUNDS - 1
        stages += [
            collect(f"collect_shift_r{r}", raws[-1]),
            convert(f"convert_shift_r{r}", raws, tuples),
            label(f"label_shift_r{r}", "shift", tuples, labels, grasp_model),
            Stage(
                f"train_shift_r{r}",
                "train_shift",
                f"{_p('train_shift')} --tuples {tuples} --labels {labels} "
                f"--grasp-model {grasp_model} --out {train}",
                inputs=(tuples, labels, grasp_model),
                params=("train_shift",),
                outs=(train,),
            ),
            export(
                "export_shift" if last else f"export_shift_r{r}",
                train,
                "data/models/shift" if last else f"data/models/shift_r{r}",
                calibration=tuples,
            ),
        ]
    stages.append(
        Stage(
            "evaluate_shift",
            "evaluate_shift",
            f"--params {PARAMS} --model data/models/shift --out data/reports/shift "
            f"--labels {labels}",
            inputs=("data/models/shift", labels),
            params=("evaluate_shift",),
            **_report("data/reports/shift", ("heatmaps.png", "threshold_sweep.png")),
        )
    )
    return Chain(
        "Shifting (section 5.4) happens in the small bin. First three more grasp rounds there, "
        "with the\nobjects arranged against walls and in corners: one with the final grasp "
        "model, two with the\nsmall-bin model of the round before (on-policy, so the model "
        "tries and unlearns its own false\npositives), each retrained on all grasps so far "
        "(data/models/grasp_shift: the thesis trains its grasp\nmodel in the shifting setup, "
        "on 25 000 grasps, and asks for >= 15 000 for reliable rho). Then two\nshift rounds: "
        "random shifts, then shifts chosen by the combined model with the exploration\nof "
        "section 5.4.1. Every shift is labelled with that grasp model (eq. 5.10), so "
        "retraining\nit relabels the shifts; the shift network is combined with it into "
        "data/models/shift and\nevaluated with Fig. 5.29.",
        stages,
    )


def semantic_chain() -> Chain:
    tuples = "data/tuples/semantic.parquet"
    grasp_labels, contrastive = (
        "data/labels/grasp_semantic.parquet",
        "data/labels/contrastive.parquet",
    )
    stages = [
        collect("collect_semantic", "data/raw/semantic"),
        convert("convert_semantic", ["data/raw/semantic"], tuples),
        label("label_grasp_semantic", "grasp", tuples, grasp_labels),
        label("label_contrastive", "contrastive", tuples, contrastive),
        Stage(
            "train_semantic",
            "train_semantic",
            f"--params {PARAMS} --tuples {tuples} --grasp-labels {grasp_labels} "
            f"--contrastive-labels {contrastive} --grasp-model data/models/grasp "
            "--out data/train/semantic",
            inputs=(tuples, grasp_labels, contrastive, "data/models/grasp"),
            params=("train_semantic",),
            outs=("data/train/semantic",),
        ),
        export(
            "export_semantic", "data/train/semantic", "data/models/semantic", calibration=tuples
        ),
        Stage(
            "evaluate_semantic",
            "evaluate_semantic",
            f"--params {PARAMS} --model data/models/semantic --grasp-model data/models/grasp "
            "--out data/reports/semantic",
            inputs=("data/models/semantic", "data/models/grasp"),
            params=("evaluate_semantic",),
            **_report("data/reports/semantic"),
        ),
    ]
    return Chain(
        "Semantic grasping (section 5.5) builds on the final grasp model: a collection round "
        "in which\nevery grasped object is imaged on the object table (no retraining in "
        "between, as in the\nthesis), contrastive labels (eq. 5.12), the object network and "
        "the semantic grasp network\n(data/models/semantic, with data/models/semantic/object), "
        "evaluated with Table 5.11.",
        stages,
    )


PLACE_ROUNDS = 2


def place_chain() -> Chain:
    stages, raws = [], []
    for r in range(PLACE_ROUNDS):
        raws.append(f"data/raw/place_r{r}")
        tuples = f"data/tuples/place_r{r}.parquet"
        grasp_labels, hindsight = (
            f"data/labels/grasp_place_r{r}.parquet",
            f"data/labels/hindsight_r{r}.parquet",
        )
        train = f"data/train/place_r{r}"
        last = r == PLACE_ROUNDS - 1
        stages += [
            collect(f"collect_place_r{r}", raws[-1]),
            convert(f"convert_place_r{r}", raws, tuples),
            label(f"label_grasp_place_r{r}", "grasp", tuples, grasp_labels),
            label(f"label_hindsight_r{r}", "hindsight", tuples, hindsight),
            Stage(
                f"train_place_r{r}",
                "train_place",
                f"--params {PARAMS} --tuples {tuples} --grasp-labels {grasp_labels} "
                f"--labels {hindsight} --out {train}",
                inputs=(tuples, grasp_labels, hindsight),
                params=("train_place",),
                outs=(train,),
            ),
            export(
                f"export_place_r{r}",
                train,
                "data/models/place" if last else f"data/models/place_r{r}",
                entry="export_place",
            ),
        ]
    stages.append(
        Stage(
            "evaluate_place",
            "evaluate_place",
            f"--params {PARAMS} --model data/models/place --out data/reports/place",
            inputs=("data/models/place",),
            params=("evaluate_place",),
            **_report("data/reports/place"),
        )
    )
    return Chain(
        "Pick-and-place (chapter 6): a round of grasps by the final grasp model with random "
        "places\ninto the other bin, goals drawn from the goal database; labels (section 6.4) "
        "and the three\nnetworks (Fig. 6.4); then a round with the pick-and-place model "
        "(Prob(N), section 6.6),\nretrained on both rounds into data/models/place and "
        "evaluated (Figs. 6.8, 6.10, 6.11).",
        stages,
    )


CHAINS = (grasp_chain, six_dof_chain, shift_chain, semantic_chain, place_chain)


# --- dvc.yaml ----------------------------------------------------------------------------------


def _flow(items: Iterable[str]) -> str:
    return "[" + ", ".join(items) + "]"


def _uncached(key: str, paths: Iterable[str]) -> list[str]:
    return [f"    {key}:", *(f"      - {p}: {{cache: false}}" for p in paths)]


def _stage_lines(stage: Stage, params: dict) -> list[str]:
    lines = [f"  {stage.name}:", f"    cmd: {stage.cmd}", f"    deps: {_flow(stage.deps(params))}"]
    if stage.params:
        lines.append(f"    params: {_flow(stage.params)}")
    if stage.outs:
        lines.append(f"    outs: {_flow(stage.outs)}")
    if stage.reports:
        lines += _uncached("outs", stage.reports)
    if stage.plots:
        lines += _uncached("plots", stage.plots)
    lines += _uncached("metrics", [*stage.metrics, time_file(stage.name).as_posix()])
    return lines


def render(params: dict) -> str:
    """The text of ``dvc.yaml`` for ``params`` (the parsed ``params.yaml``)."""
    lines = []
    seen: set[str] = set()
    for make in CHAINS:
        chain = make()
        lines += ["", *(f"  # {line}".rstrip() for line in chain.comment.splitlines())]
        for stage in chain.stages:
            if stage.name in seen:
                raise ValueError(f"stage {stage.name!r} defined twice")
            seen.add(stage.name)
            missing = [s for s in stage.params if s not in params]
            if missing:
                raise ValueError(f"stage {stage.name}: no params section {missing}")
            lines += _stage_lines(stage, params)
    return HEADER + "stages:" + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--params", type=Path, default=ROOT / PARAMS, help="params.yaml to read")
    parser.add_argument("--out", type=Path, default=ROOT / "dvc.yaml", help="file to write")
    parser.add_argument(
        "--check", action="store_true", help="only compare; exit 1 if the file differs"
    )
    args = parser.parse_args(argv)
    text = render(yaml.safe_load(args.params.read_text()))
    if args.check:
        current = args.out.read_text() if args.out.is_file() else ""
        if current != text:
            print(f"{args.out} is out of date: run python -m stages.graph", file=sys.stderr)
            return 1
        return 0
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
