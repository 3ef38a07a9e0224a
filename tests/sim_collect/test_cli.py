"""The simulated cell's command line: ``python -m sim_collect --help`` names what it can do."""

from typer.testing import CliRunner

from sim_collect.cli import TASK_HELP, app
from sim_collect.tasks import TASK_NAMES, policies


def test_help_names_every_task_and_every_policy():
    assert tuple(TASK_HELP) == TASK_NAMES
    result = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "400"})
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    for task in TASK_NAMES:
        assert f"{task}: {', '.join(sorted(policies(task)))}" in text
        assert f"{task}: {TASK_HELP[task]}" in text
    assert "(seed, i)" in text
