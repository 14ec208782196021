"""trackjax.progress (bars with ETA, --quiet) and trackjax._io's provenance stamp."""

import io
import json
import subprocess

import pytest

from trackjax._io import provenance, write_json
from trackjax._paths import REPO
from trackjax.progress import Progress, tick


def test_progress_messages_and_bar():
    buf = io.StringIO()
    with Progress(stream=buf) as p:
        p("stage one")
        for i in range(5):
            tick(p, i + 1, 5, "runs")
        p("stage two")
    text = buf.getvalue()
    assert "stage one" in text and "stage two" in text
    assert "runs" in text and "5/5" in text  # tqdm's done/total of the last refresh
    assert p._bar is None  # a bar at its total closes


def test_progress_quiet_prints_nothing():
    buf = io.StringIO()
    p = Progress(quiet=True, stream=buf)
    p("hidden")
    tick(p, 1, 3, "runs")
    p.close()
    assert buf.getvalue() == ""


def test_tick_ignores_plain_callables():
    seen = []
    tick(seen.append, 1, 2, "runs")  # print-like callables get stage lines only
    tick(None, 1, 2)
    assert seen == []


def test_new_label_starts_new_bar():
    buf = io.StringIO()
    p = Progress(stream=buf)
    tick(p, 1, 4, "a")
    bar_a = p._bar
    tick(p, 1, 2, "b")
    assert p._bar is not bar_a and p._bar.total == 2
    p.close()


def test_results_json_stamped(tmp_path):
    path = write_json(tmp_path / "r.json", {"x": 1.0})
    rec = json.loads(path.read_text())
    prov = rec["provenance"]
    assert rec["x"] == 1.0
    assert prov["versions"]["jax"] and prov["versions"]["numpy"] and prov["versions"]["python"]
    assert isinstance(prov["command"], str)
    if (REPO / ".git").exists():
        head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
        assert prov["git_commit"] == head
        assert isinstance(prov["git_dirty"], bool)
    # opt-out (checkpoints) and non-dict results are not stamped
    assert "provenance" not in json.loads(write_json(tmp_path / "c.json", {"a": 1},
                                                     stamp=False).read_text())
    assert json.loads(write_json(tmp_path / "l.json", [1, 2]).read_text()) == [1, 2]


def test_provenance_command_is_portable():
    prov = provenance([str(REPO / "scripts" / "x.py"), "--out", str(REPO / "docs")])
    assert str(REPO) not in prov["command"]
    assert prov["command"].startswith("x.py --out ./docs")


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_stamped_json_still_has_no_nan(tmp_path, value):
    rec = json.loads(write_json(tmp_path / "n.json", {"v": value}).read_text())
    assert rec["v"] is None


def test_committed_results_hold_no_absolute_paths():
    """Committed documents, results and notebooks name files relative to the repository."""
    if not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    files = subprocess.run(["git", "-C", str(REPO), "ls-files", "docs", "benchmarks",
                            "notebooks", "optimize_out", "README.md"],
                           capture_output=True, text=True, check=True).stdout.split()
    needles = {str(REPO) + "/", str(REPO.parent) + "/shared", "/work/main/", "/work/shared/"}
    bad = []
    for name in files:
        path = REPO / name
        if path.suffix not in {".md", ".json", ".ipynb", ".csv", ".txt", ".toml"}:
            continue
        text = path.read_text(errors="replace")
        bad += [f"{name}: {n}" for n in needles if n in text]
    assert not bad, bad
