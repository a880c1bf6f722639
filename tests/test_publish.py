"""Results pages (`vsloco.studies.publish`): `vsloco study population --quick --publish` (eight
walks of 3 s, about 15 s) and `vsloco report` on copies of its folder: the header's facts against
what the run recorded, the figure links, the index, the stale line, and bad input."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from test_doc_links import broken_links
from vsloco.studies import cli, publish


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    """`vsloco study population --quick --publish` once: (study folder, docs folder, argv)."""
    root = tmp_path_factory.mktemp("pub")
    study, docs = root / "study", root / "docs"
    argv = ["study", "population", "--quick", "--out", str(study), "--no-progress", "--jobs", "1",
            "--publish", "--docs", str(docs)]
    assert cli.main(argv) == 0
    return study, docs, argv


def _copy(study: Path, dest: Path) -> Path:
    """The folder's study.json, page and figures (what the publisher reads)."""
    dest.mkdir(parents=True)
    for p in study.iterdir():
        if p.is_file():
            shutil.copyfile(p, dest / p.name)
    return dest


def _table(page: str) -> dict[str, str]:
    return {m.group(1): m.group(2) for m in re.finditer(r"^\| (\w[\w ]*) \| (.*) \|$", page, re.M)}


def test_the_study_records_how_it_was_made(quick_study):
    study, _, argv = quick_study
    session = json.loads((study / "study.json").read_text())["sessions"][-1]
    assert session["command"] == "vsloco " + " ".join(argv)
    assert session["machine"]["cpu_count"] == os.cpu_count()
    assert session["code"] == publish.code_version()  # the code of this checkout, not edited while it ran
    assert session["finished"] and session["started"] <= session["finished"]


def test_publish_writes_the_page_with_its_header_figures_and_index(quick_study):
    study, docs, argv = quick_study
    page = docs / "results" / "population.md"
    text = page.read_text()
    own = (study / "population.md").read_text()
    assert text.splitlines()[1] == own.splitlines()[0]  # the study's title, then the header
    header = _table(text)
    assert header["command"].startswith(f"`vsloco {' '.join(argv)}` (recorded at run time)")
    assert header["code"] == publish.version_label(publish.code_version())
    assert re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC \(recorded at run time\)", header["finished"])
    assert f"{os.cpu_count()} CPUs" in header["machine"]
    for line in own.splitlines()[1:]:  # the study's own content, as it wrote it
        assert line in text
    figures = sorted(p.name for p in study.glob("*.png"))
    assert len(figures) == 3
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert sorted(links) == [f"population/{name}" for name in figures]
    assert broken_links(page) == []
    index = (docs / "results" / "index.md").read_text()
    row = next(line for line in index.splitlines() if line.startswith("| [population](population.md)"))
    assert f"`vsloco {' '.join(argv)}`" in row and header["code"] in row
    assert broken_links(docs / "results" / "index.md") == []


def _repo(root: Path) -> tuple[Path, list[str]]:
    """A git checkout with a studies/ folder: (its studies/ folder, [commit 1, commit 2 (a code
    change), commit 3 (a docs change)])."""
    git = ["git", "-C", str(root), "-c", "user.email=t@t", "-c", "user.name=t"]
    (root / "studies").mkdir(parents=True)
    (root / "docs").mkdir()
    subprocess.run(git + ["init", "-q"], check=True)
    commits = []
    for name, text in (("studies/a.py", "x = 1\n"), ("studies/a.py", "x = 2\n"), ("docs/a.md", "notes\n")):
        (root / name).write_text(text)
        subprocess.run(git + ["add", "."], check=True)
        subprocess.run(git + ["commit", "-q", "-m", name], check=True)
        commits.append(subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip())
    return root / "studies", commits


def test_a_page_made_with_other_code_says_so_at_its_top(quick_study, tmp_path, monkeypatch):
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    study, _, _ = quick_study
    package, (one, two, three) = _repo(tmp_path / "repo")
    monkeypatch.setattr(publish, "checkout", lambda package_dir=None: package.parent)
    folder = _copy(study, tmp_path / "made")
    record = json.loads((folder / "study.json").read_text())
    record["sessions"][-1]["code"] = {"vsloco": "0.1.0", "commit": one, "dirty": False}
    (folder / "study.json").write_text(json.dumps(record))
    docs = tmp_path / "docs"
    assert cli.main(["report", str(folder), "--docs", str(docs)]) == 0
    lines = (docs / "results" / "population.md").read_text().splitlines()
    assert lines[3].startswith(f"> **Not regenerated since the code changed:** made with vsloco 0.1.0, git {one[:12]}; "
                               f"the code has changed since (now vsloco ")
    assert f"git {three[:12]})" in lines[3]
    assert "| stale |" in (docs / "results" / "index.md").read_text()
    assert cli.main(["report", "--check", "--docs", str(docs)]) == 1
    # made at the second commit: only docs changed since, so the page is current, and re-stamping says so
    record["sessions"][-1]["code"]["commit"] = two
    (folder / "study.json").write_text(json.dumps(record))
    assert cli.main(["report", str(folder), "--docs", str(docs)]) == 0
    text = (docs / "results" / "population.md").read_text()
    assert "Not regenerated" not in text and "| current |" in (docs / "results" / "index.md").read_text()
    assert cli.main(["report", "--check", "--docs", str(docs)]) == 0
    # resumed with the code of now, its runs made before kept: stale all the same, and said
    record["sessions"] = [{**record["sessions"][-1], "code": {"vsloco": "0.1.0", "commit": one, "dirty": False}},
                          {**record["sessions"][-1], "code": {"vsloco": "0.1.0", "commit": three, "dirty": False}}]
    (folder / "study.json").write_text(json.dumps(record))
    assert cli.main(["report", str(folder), "--docs", str(docs)]) == 0
    text = (docs / "results" / "population.md").read_text()
    assert f"made with vsloco 0.1.0, git {one[:12]}; the code has changed since" in text
    assert f"git {three[:12]} (resumed: earlier runs made with vsloco 0.1.0, git {one[:12]})" in text
    record["sessions"] = record["sessions"][1:]
    (folder / "study.json").write_text(json.dumps(record))
    assert cli.main(["report", str(folder), "--docs", str(docs)]) == 0
    (package / "a.py").write_text("x = 3\n")  # the code changes after the page: `vsloco report` re-stamps it
    assert cli.main(["report", "--docs", str(docs)]) == 0
    assert "the code has changed since (now vsloco" in (docs / "results" / "population.md").read_text()
    assert f"git {three[:12]}-dirty)" in (docs / "results" / "population.md").read_text()


def test_a_folder_from_before_the_record_says_what_it_does_not_know(quick_study, tmp_path):
    study, _, _ = quick_study
    folder = _copy(study, tmp_path / "old")
    record = json.loads((folder / "study.json").read_text())
    del record["sessions"]
    record["options"] = {"modes": ["variable", "high"]}
    record["config"]["seed"] = 1
    (folder / "study.json").write_text(json.dumps(record))
    docs = tmp_path / "docs"
    assert cli.main(["report", str(folder), "--docs", str(docs)]) == 0
    page = docs / "results" / "population-seed1.md"  # not the seed-0 page
    header = _table(page.read_text())
    assert header["command"].startswith("`vsloco study population --modes variable,high --seed 1` (reconstructed")
    assert header["code"] == header["machine"] == "not recorded"
    assert "modification time of population.md" in header["finished"]
    assert "cannot be told" in page.read_text().splitlines()[3]
    assert broken_links(page) == []


def test_index_lists_every_page(quick_study, tmp_path):
    study, _, _ = quick_study
    a, b = _copy(study, tmp_path / "a"), _copy(study, tmp_path / "b")
    docs = tmp_path / "docs"
    assert cli.main(["report", str(a), "--docs", str(docs)]) == 0
    assert cli.main(["report", str(b), "--docs", str(docs), "--page", "population-again"]) == 0
    rows = [line for line in (docs / "results" / "index.md").read_text().splitlines() if line.startswith("| [")]
    assert [r.split("]")[0] for r in rows] == ["| [population", "| [population-again"]


def _bad_folders(root: Path, study: Path) -> dict[str, Path]:
    root.mkdir()
    empty = root / "empty"
    empty.mkdir()
    unknown = _copy(study, root / "unknown")
    (unknown / "study.json").write_text(json.dumps({"study": "nonsense"}))
    damaged = _copy(study, root / "damaged")
    (damaged / "study.json").write_text("{")
    unfinished = _copy(study, root / "unfinished")
    (unfinished / "population.md").unlink()
    interrupted = _copy(study, root / "interrupted")
    record = json.loads((interrupted / "study.json").read_text())
    record["sessions"].append({**record["sessions"][-1], "finished": None})
    (interrupted / "study.json").write_text(json.dumps(record))
    return {"not a folder": root / "missing", "no study.json": empty, "'nonsense' is unknown": unknown,
            "cannot be read": damaged, "no population.md": unfinished, "did not finish": interrupted}


def test_bad_input_is_one_line_and_exit_2(quick_study, tmp_path, capsys):
    study, _, _ = quick_study
    docs = tmp_path / "docs"
    for needle, folder in _bad_folders(tmp_path / "bad", study).items():
        assert cli.main(["report", str(folder), "--docs", str(docs)]) == 2, needle
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("vsloco: error: ") and needle in err, (needle, err)
    a_file = tmp_path / "file"
    a_file.write_text("")
    argvs = {"cannot write": ["report", str(study), "--docs", str(a_file)],
             "would both be": ["report", str(study), str(_copy(study, tmp_path / "twin")), "--docs", str(docs)],
             "only with one study folder": ["report", str(study), str(study), "--page", "x", "--docs", str(docs)],
             "--page 'Bad name'": ["report", str(study), "--page", "Bad name", "--docs", str(docs)],
             "--check: takes no DIR": ["report", "--check", str(study)]}
    for needle, argv in argvs.items():
        assert cli.main(argv) == 2, needle
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err, (needle, err)
    assert not (docs / "results" / "population.md").exists()  # nothing published by a refused call


def test_study_publish_to_an_unwritable_docs_is_refused_before_it_runs(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("")
    out = tmp_path / "never"
    assert cli.main(["study", "population", "--quick", "--out", str(out), "--publish", "--docs", str(a_file)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write" in err
    assert not out.exists()
    assert cli.main(["study", "population", "--quick", "--out", str(out), "--docs", str(tmp_path)]) == 2
    assert "--docs: only with --publish" in capsys.readouterr().err


def test_a_change_to_another_studys_module_leaves_a_page_current(tmp_path, monkeypatch):
    """Staleness looks at the code a study's results depend on: its own module and the
    experiments it imports, the rest of the code folders, not the other studies' modules."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    root = tmp_path / "repo"
    git = ["git", "-C", str(root), "-c", "user.email=t@t", "-c", "user.name=t"]
    (root / "studies" / "experiments").mkdir(parents=True)
    files = {"population_study.py": "MODES = {}\n", "tank_study.py": "x = 1\n",
             "step_height_study.py": "from vsloco.studies.experiments.population_study import MODES\n"}
    for name, text in files.items():
        (root / "studies" / "experiments" / name).write_text(text)
    (root / "studies" / "sweep.py").write_text("y = 1\n")
    subprocess.run(git + ["init", "-q"], check=True)
    subprocess.run(git + ["add", "."], check=True)
    subprocess.run(git + ["commit", "-q", "-m", "one"], check=True)
    made = {"vsloco": "0.1.0", "dirty": False,
            "commit": subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()}
    now = {**made, "dirty": True}
    monkeypatch.setattr(publish, "checkout", lambda package_dir=None: root)

    def states():
        return {s: publish._change(made, now, s)[0] for s in ("population", "step-height", "tank")}

    (root / "studies" / "experiments" / "tank_study.py").write_text("x = 2\n")
    assert states() == {"population": "current", "step-height": "current", "tank": "stale"}
    (root / "studies" / "experiments" / "population_study.py").write_text("MODES = {'high': 1}\n")
    assert states() == {"population": "stale", "step-height": "stale", "tank": "stale"}  # imported
    subprocess.run(git + ["checkout", "-q", "--", "."], check=True)
    (root / "studies" / "sweep.py").write_text("y = 2\n")  # shared machinery: every page
    assert set(states().values()) == {"stale"}
    assert publish._change(made, now, "no-such-study")[0] == "stale"
