"""The chains of the DVC graph, one per skill (thesis sections 4.1, 5.1.3, 5.2, 5.3, 5.4, 5.5,
6.6): lists of :class:`stages.dvc_stages.Stage` that :mod:`stages.graph` writes to ``dvc.yaml``.

Stage names and commands are the contract with ``dvc.lock``: a stage whose name, command,
dependencies, params or outputs change reruns.
"""

from __future__ import annotations

from stages.dvc_stages import (
    PARAMS,
    Chain,
    Stage,
    collect,
    convert,
    export,
    label,
    label_actor_critic,
    params_args,
    report_outputs,
    train_actor_critic,
    train_grasp,
)

GRASP_ROUNDS = 4


def round_data(tag: str, r: int) -> tuple[str, str, str]:
    """``(tuples, labels, training folder)`` of round ``r`` of the chain ``tag``."""
    infix, suffix = (f"{tag}_", f"_{tag}") if tag else ("", "")
    return (
        f"data/tuples/{infix}r{r}.parquet",
        f"data/labels/grasp{suffix}_r{r}.parquet",
        f"data/train/grasp{suffix}_r{r}",
    )


def grasp_rounds(
    tag: str = "", last_also: tuple[str, str] | None = None
) -> tuple[list[Stage], str, str]:
    """The self-supervised grasp rounds of a chain: ``(stages, last tuples, last labels)``.

    ``tag`` names a variant's data beside the planar chain's (``"6dof"``: ``collect_6dof_r0``,
    ``data/raw/6dof_r0``, ``data/models/grasp_6dof``); empty for the planar chain.
    ``last_also``: ``(tuples, labels)`` of another chain that the last round trains on before
    this chain's own."""
    infix, suffix = (f"{tag}_", f"_{tag}") if tag else ("", "")
    stages, raws = [], []
    for r in range(GRASP_ROUNDS):
        raws.append(f"data/raw/{infix}r{r}")
        tuples, labels, train = round_data(tag, r)
        last = r == GRASP_ROUNDS - 1
        stages += [
            collect(f"collect_{infix}r{r}", raws[-1]),
            convert(f"convert_{infix}r{r}", raws, tuples),
            label(f"label_grasp{suffix}_r{r}", "grasp", tuples, labels),
            train_grasp(
                f"train_grasp{suffix}_r{r}",
                "train_grasp",
                [last_also, (tuples, labels)] if last and last_also else [(tuples, labels)],
                train,
            ),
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
            **report_outputs(
                "data/reports/grasp", ("heatmaps.png", "resolution.png", "dataset_size.png")
            ),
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
    planar_tuples, planar_labels, _ = round_data("", GRASP_ROUNDS - 1)
    stages, tuples, _ = grasp_rounds("6dof", last_also=(planar_tuples, planar_labels))
    stages.append(
        Stage(
            "evaluate_6dof",
            "evaluate_6dof",
            f"--params {PARAMS} --model data/models/grasp_6dof --planar-model data/models/grasp "
            f"--tuples {tuples} --out data/reports/six_dof",
            inputs=("data/models/grasp_6dof", "data/models/grasp", tuples),
            params=("evaluate_6dof",),
            **report_outputs("data/reports/six_dof", ("tilt_histograms.png",)),
        )
    )
    return Chain(
        "6-DoF grasping with model-based adaptive primitives (section 5.2): the same rounds in "
        "the cell\nwith lateral hinges, every grasp the planar choice completed planar first "
        "(the planar pose\nwhere the hand clears the depth image, else the least clearing tilt, "
        "5.2.3), so the planar\nnetwork learns the rewards of completed grasps; the last round "
        "trains on the planar chain's\nlast tuples too. Evaluated against the planar model, "
        "with normal and short fingers\n(Table 5.2).",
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
            train_grasp(f"train_grasp_shift{suffix}", section, [(tuples, labels)], train),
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
                f"{params_args('train_shift')} --tuples {tuples} --labels {labels} "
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
            **report_outputs("data/reports/shift", ("heatmaps.png", "threshold_sweep.png")),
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
            **report_outputs("data/reports/semantic"),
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
            **report_outputs("data/reports/place"),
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


ACTOR_CRITIC_ROUNDS = 3


def actor_critic_chain() -> Chain:
    stages, raws, trains = [], [], []
    for r in range(ACTOR_CRITIC_ROUNDS):
        raws.append(f"data/raw/ac_r{r}")
        tuples, labels = f"data/tuples/ac_r{r}.parquet", f"data/labels/actor_critic_r{r}.parquet"
        trains.append(f"data/train/actor_critic_r{r}")
        last = r == ACTOR_CRITIC_ROUNDS - 1
        stages += [
            collect(f"collect_ac_r{r}", raws[-1]),
            convert(f"convert_ac_r{r}", raws, tuples),
            label_actor_critic(f"label_actor_critic_r{r}", "label_actor_critic", tuples, labels),
            train_actor_critic(
                f"train_actor_critic_r{r}", f"train_actor_critic_r{r}", tuples, labels, trains[-1]
            ),
            export(
                "export_actor_critic" if last else f"export_actor_critic_r{r}",
                trains[-1],
                "data/models/actor_critic" if last else f"data/models/actor_critic_r{r}",
            ),
        ]
    ignore_labels = "data/labels/actor_critic_ignore.parquet"
    stages += [
        label_actor_critic(
            "label_actor_critic_ignore", "label_actor_critic_ignore", tuples, ignore_labels
        ),
        train_actor_critic(
            "train_actor_critic_ignore",
            f"train_actor_critic_r{ACTOR_CRITIC_ROUNDS - 1}",
            tuples,
            ignore_labels,
            "data/train/actor_critic_ignore",
        ),
        export(
            "export_actor_critic_ignore",
            "data/train/actor_critic_ignore",
            "data/models/actor_critic_ignore",
        ),
    ]
    models = {
        "--model": "data/models/actor_critic",
        "--ignore-model": "data/models/actor_critic_ignore",
        "--demo-model": "data/models/actor_critic_r0",
        "--planar-model": "data/models/grasp",
    }
    stages.append(
        Stage(
            "evaluate_actor_critic",
            "evaluate_actor_critic",
            f"--params {PARAMS} "
            + " ".join(f"{flag} {path}" for flag, path in models.items())
            + f" --rounds {' '.join(trains)} --out data/reports/actor_critic",
            inputs=(*models.values(), *trains),
            params=("evaluate_actor_critic",),
            **report_outputs("data/reports/actor_critic", ("bc_weight.png",)),
        )
    )
    return Chain(
        "6-DoF grasping with the fully convolutional actor-critic (section 5.3): round 0 "
        "records the\nscripted demonstrator's grasps in the cell with lateral hinges "
        "(standing in for the human\ndemonstrations); each round labels r_g and r_b "
        "(eq. 5.5, 5.6), trains the critic and then the\nactor at a w_b annealed from 1 "
        "to 0 (eq. 5.7), and the next round collects with it (Prob(n),\nthe action noise "
        "of eq. 5.8). A twin of the last model learns without collisions as failures\n"
        "(Table 5.7); evaluated against the planar model (Tables 5.5-5.7, Fig. 5.24).",
        stages,
    )


CHAINS = (grasp_chain, six_dof_chain, actor_critic_chain, shift_chain, semantic_chain, place_chain)
