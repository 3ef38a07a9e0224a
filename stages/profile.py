"""Params profiles: overlays merged over ``params.yaml`` at run time, never written over it.

A profile (``profiles/<name>.yaml``) holds only the values that differ from the default
``params.yaml``. ``python -m stages.profile PROFILE --run-dir runs/<name>`` makes the run
folder a git worktree of ``HEAD`` (detached; it shares this checkout's DVC cache), writes the
merged params there as its ``params.yaml`` and prints the folder; ``make repro PROFILE=...``
then runs ``dvc repro`` in it. The default checkout and its ``params.yaml`` stay as they are.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


class ProfileError(ValueError):
    """A profile that does not fit the params it overlays."""


def merge(base: dict, overlay: dict, where: str = "") -> dict:
    """``base`` with ``overlay``'s values, recursively for mappings. Every overlay key must
    exist in ``base`` (a typo would otherwise be a silent no-op); a mapping replaces only a
    mapping."""
    merged = dict(base)
    for key, value in overlay.items():
        path = f"{where}{key}"
        if key not in base:
            raise ProfileError(f"profile sets {path!r}, which params.yaml does not have")
        if isinstance(value, dict) != isinstance(base[key], dict):
            raise ProfileError(f"profile sets {path!r} to {value!r}; params.yaml has {base[key]!r}")
        merged[key] = merge(base[key], value, f"{path}.") if isinstance(value, dict) else value
    return merged


def merged_params(profile: Path, params: Path = ROOT / "params.yaml") -> dict:
    """The default params with ``profile`` merged over them."""
    for path in (params, profile):
        if not path.is_file():
            raise FileNotFoundError(f"no such file: {path}")
    overlay = yaml.safe_load(profile.read_text()) or {}
    if not isinstance(overlay, dict):
        raise ProfileError(f"{profile} is not a mapping of params sections")
    return merge(yaml.safe_load(params.read_text()), overlay)


def _git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, check=True, capture_output=True, text=True
    ).stdout.strip()


def prepare_run_dir(run_dir: Path, params: dict) -> Path:
    """Make ``run_dir`` a worktree of ``HEAD`` with ``params`` as its ``params.yaml``.

    An existing run folder is moved to ``HEAD``; one with changes of its own (other than its
    params.yaml) is refused rather than overwritten."""
    run_dir = run_dir.resolve()
    head = _git("rev-parse", "HEAD")
    if not run_dir.exists():
        _git("worktree", "add", "--detach", str(run_dir), head)
    else:
        changed = [
            path
            for path in _git("diff", "--name-only", "HEAD", cwd=run_dir).splitlines()
            if path != "params.yaml"
        ]
        if changed:
            raise ProfileError(f"{run_dir} has changes of its own: {changed}")
        _git("checkout", "--quiet", "--", "params.yaml", cwd=run_dir)
        _git("checkout", "--quiet", "--detach", head, cwd=run_dir)
    cache = ROOT / ".dvc" / "cache"
    subprocess.run(
        [sys.executable, "-m", "dvc", "config", "--local", "cache.dir", str(cache)],
        cwd=run_dir,
        check=True,
        capture_output=True,
    )
    text = f"# {run_dir.name}: params.yaml merged with its profile by stages.profile\n"
    (run_dir / "params.yaml").write_text(text + yaml.safe_dump(params, sort_keys=False))
    return run_dir


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("profile", type=Path, help="profile overlay, e.g. profiles/thesis.yaml")
    parser.add_argument("--run-dir", type=Path, help="run folder (default runs/<profile name>)")
    parser.add_argument(
        "--print", action="store_true", help="print the merged params instead of preparing"
    )
    args = parser.parse_args(argv)
    try:
        params = merged_params(args.profile)
        if args.print:
            print(yaml.safe_dump(params, sort_keys=False), end="")
            return 0
        run_dir = prepare_run_dir(args.run_dir or ROOT / "runs" / args.profile.stem, params)
    except (ProfileError, FileNotFoundError, subprocess.CalledProcessError) as error:
        parser.error(str(error))
    print(run_dir)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
