"""Params profiles are overlays: merged over params.yaml, never copied over it."""

import subprocess
from pathlib import Path

import pytest
import yaml

from stages.profile import ProfileError, merge, merged_params, prepare_run_dir

ROOT = Path(__file__).resolve().parents[1]


def test_an_overlay_changes_only_what_it_names():
    base = {"a": {"x": 1, "y": [1, 2]}, "b": 2}
    assert merge(base, {"a": {"x": 5}}) == {"a": {"x": 5, "y": [1, 2]}, "b": 2}
    assert base["a"]["x"] == 1  # the base is not changed


def test_a_typo_or_a_wrong_shape_is_refused():
    with pytest.raises(ProfileError, match=r"'a\.z', which params\.yaml does not have"):
        merge({"a": {"x": 1}}, {"a": {"z": 1}})
    with pytest.raises(ProfileError, match="'a' to 3"):
        merge({"a": {"x": 1}}, {"a": 3})


def test_the_thesis_profile_scales_the_default_up_and_keeps_the_rest():
    default = yaml.safe_load((ROOT / "params.yaml").read_text())
    thesis = merged_params(ROOT / "profiles" / "thesis.yaml")
    assert set(thesis) == set(default)
    assert thesis["collect_r1"]["attempts"] > default["collect_r1"]["attempts"]
    assert thesis["collect_r1"]["model"] == default["collect_r1"]["model"]
    assert thesis["evaluate_grasp"]["oracle"] == default["evaluate_grasp"]["oracle"]


def test_a_run_dir_is_a_worktree_of_head_with_the_merged_params(tmp_path):
    run_dir = tmp_path / "thesis"
    params = merged_params(ROOT / "profiles" / "thesis.yaml")
    try:
        prepare_run_dir(run_dir, params)
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=run_dir, capture_output=True, text=True
        ).stdout.strip()
        assert (
            head
            == subprocess.run(
                ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True
            ).stdout.strip()
        )
        assert yaml.safe_load((run_dir / "params.yaml").read_text()) == params
        prepare_run_dir(run_dir, params)  # again: params.yaml is its only change
        (run_dir / "README.md").write_text("changed\n")
        with pytest.raises(ProfileError, match="changes of its own"):
            prepare_run_dir(run_dir, params)
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(run_dir)], cwd=ROOT)


def test_an_overlay_can_send_every_collection_to_a_ray_cluster():
    """The README's cluster recipe: executor and address are keys of every collect_* section."""
    default = yaml.safe_load((ROOT / "params.yaml").read_text())
    collects = [name for name in default if name.startswith("collect_")]
    overlay = {name: {"executor": "ray", "address": "auto"} for name in collects}
    merged = merge(default, overlay)
    assert {merged[n]["executor"] for n in collects} == {"ray"}
    assert {default[n]["executor"] for n in collects} == {"local"}
