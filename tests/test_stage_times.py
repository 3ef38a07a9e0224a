"""Every stage records its time (stages/timed.py) and stages/times.py tabulates them."""

import json
from pathlib import Path

import yaml

from stages import timed, times
from stages.graph import ROOT


def test_every_stage_runs_through_the_timer_and_declares_its_time_file():
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name, stage in stages.items():
        assert stage["cmd"].startswith(f"python -m stages.timed {name} "), name
        metrics = [next(iter(m)) for m in stage["metrics"]]
        assert f"data/metrics/times/{name}.json" in metrics, name


def test_a_stage_is_timed_and_a_failing_one_leaves_no_time_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    assert timed.main(["ok_stage", "graph", "--help"]) == 0
    record = json.loads(Path("data/metrics/times/ok_stage.json").read_text())
    assert record["stage"] == "ok_stage" and record["wall_s"] > 0 and record["cores"] >= 1
    assert record["cpu_model"]
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file() and "cpu family" in cpuinfo.read_text():  # x86 Linux
        assert "cpu family" in record["cpu_model"]  # the generation, not the brand alone
    assert timed.main(["bad_stage", "graph", "--params", "missing.yaml"]) != 0
    assert not Path("data/metrics/times/bad_stage.json").exists()


def test_the_table_is_slowest_first_with_the_backend_of_the_stages_metrics(tmp_path, capsys):
    folder = tmp_path / "times"
    folder.mkdir()
    for stage, wall in (("fast", 30.0), ("slow", 600.0)):
        record = {
            "stage": stage,
            "wall_s": wall,
            "cpu_s": wall * 2,
            "peak_rss_mb": 100.0,
            "cpu_model": "Test CPU",
            "cores": 2,
        }
        (folder / f"{stage}.json").write_text(json.dumps(record))
    (folder / "junk.json").write_text("[1, 2")
    metrics = tmp_path / "slow_metrics.json"
    metrics.write_text(json.dumps({"backend": "onnx"}))
    dvc_file = tmp_path / "dvc.yaml"
    dvc_file.write_text(yaml.safe_dump({"stages": {"slow": {"metrics": [{str(metrics): {}}]}}}))
    assert times.main([str(folder), "--dvc-file", str(dvc_file)]) == 0
    out, err = capsys.readouterr()
    rows = [
        line for line in out.splitlines() if line.startswith("| slow") or line.startswith("| fast")
    ]
    assert rows[0].startswith("| slow | 10.0 | 20.0 | 100 | onnx | Test CPU (2) |")
    assert rows[1].startswith("| fast | 0.5 |")
    assert "**10.5**" in out and "junk.json" in err
    assert times.main([str(tmp_path / "none")]) == 1
