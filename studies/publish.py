"""Results pages: a finished study folder's page and figures in docs/results/, under a header that
says how they were made. The only writer of docs/results/.

    vsloco study NAME --out DIR --publish     # the study, then DIR's page
    vsloco report DIR [DIR ...]               # finished study folders, nothing re-run
    vsloco report                             # only re-stamp the pages and rewrite the index
    vsloco report --check                     # each page current or not; exit 1 if one is not

`--docs DOCS` (default: the docs/ folder of the checkout vsloco runs from, else ./docs) holds
results/. A study folder's page goes to results/<page>.md and its figures to results/<page>/:
<page> is the study's name (`vsloco study --help`), with "-seed<N>" when the folder's base seed
is not 0 (two population studies of seeds 0 and 1 get two pages), or `--page NAME`.

A page is the study's own page (its module's PAGE in the folder, e.g. comparison.md: tables,
notes), its figures (the image files at the top of the folder, copied; links to them rewritten,
those the page does not link listed at its end), and a header the publisher writes:
- the command that made the study: `vsloco` and its arguments as typed, recorded in study.json at
  run time (`record_session`, one entry per `vsloco study` call on the folder). A folder from
  before that record gets the command rebuilt from what study.json does hold (the study's flags;
  the base configuration's keys that differ from today's defaults, as --seed, --duration and
  --set), marked "reconstructed";
- the code version: vsloco's version and the git commit, "-dirty" when tracked files under the
  code folders (CODE_PATHS) had uncommitted changes, recorded at run time;
- the date the study finished, recorded at run time (a folder without one: the modification
  time of its page file, said so);
- the machine: CPU model and count (os.cpu_count), recorded at run time;
and results/index.md lists every page with its study, command, code version and date.
What a folder does not record is written "not recorded", never guessed.

Stale pages: every publish (and `vsloco report` with no folder) re-stamps every page in
results/: a page whose code differs from the checkout's now gets, at its top, "made with X; the
code has changed since (now Y)". "Differs" means `git diff` between the recorded commit and the
working tree touches CODE_PATHS (a change to docs or tests does not make results stale), leaving
out the other studies' modules in studies/experiments/ that the page's study does not import
(`code_paths`: a change to one study's module does not change another's results), and this
module (it writes the pages' headers from the records, and every publish re-writes them). When it
cannot be told (no commit recorded, a commit this checkout does not have, a dirty tree at run
time, no checkout now) the line says that instead. `--check` prints the state of each page and
writes nothing.
"""
from __future__ import annotations

import datetime as dt
import json
import os
import platform
import re
import shlex
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, Callable, Mapping, Sequence

from vsloco.sim.folders import write_atomic
from vsloco.studies.experiments import STUDIES, study_module
from vsloco.studies.sweep import STUDY_NAME as STUDY_JSON

RESULTS_DIR = "results"
INDEX_NAME = "index.md"
SESSIONS_KEY = "sessions"
"""study.json: the list of `vsloco study` calls on the folder (`record_session`)."""
CODE_PATHS = ("formulations", "controller", "sim", "studies", "pyproject.toml")
"""The checkout's paths whose changes change results."""
FIGURE_SUFFIXES = (".png", ".gif", ".svg", ".jpg")
MARK = "<!-- vsloco-results "
"""First line of a page: MARK, its provenance as JSON, " -->"."""
END_HEADER = "<!-- end of the publisher's header -->"
DEFAULT_SEED = 0
PAGE_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")
LINK = re.compile(r"(!?\[[^\]]*\]\()\s*<?([^)\s>]+)>?(\s*\))")
NOT_RECORDED = "not recorded"
FLAG_OF_OPTION = {"n": "--n", "quick": "--quick", "modes": "--modes", "reference": "--reference"}


class PublishError(Exception):
    """A folder that is not a finished study, or a docs folder that cannot be written (one line)."""


# --------------------------------------------------------------------------- provenance


def _git(top: Path, *argv: str) -> subprocess.CompletedProcess | None:
    try:
        return subprocess.run(["git", "-C", str(top), *argv], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.SubprocessError):
        return None


def checkout(package_dir: Path | None = None) -> Path | None:
    """The top of the git checkout whose folder `package_dir` (default: this package's, studies/)
    is, or None (git missing, or an install that merely sits inside some repository)."""
    package_dir = Path(__file__).resolve().parent if package_dir is None else package_dir
    out = _git(package_dir, "rev-parse", "--show-toplevel")
    if out is None or out.returncode != 0:
        return None
    top = Path(out.stdout.strip()).resolve()
    return top if top / package_dir.name == package_dir.resolve() else None


def code_version(package_dir: Path | None = None) -> dict[str, Any]:
    """{"vsloco": installed version or None, "commit": full hash or None, "dirty": tracked files
    under CODE_PATHS differ from the commit} of the code that runs now."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        installed: str | None = version("vsloco")
    except PackageNotFoundError:
        installed = None
    top = checkout(package_dir)
    head = _git(top, "rev-parse", "HEAD") if top is not None else None
    if head is None or head.returncode != 0:
        return {"vsloco": installed, "commit": None, "dirty": False}
    status = _git(top, "status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS)
    return {"vsloco": installed, "commit": head.stdout.strip(), "dirty": bool(status and status.stdout.strip())}


def git_commit(package_dir: Path) -> str | None:
    """The commit of the checkout `package_dir` is in (12 digits, "-dirty" when tracked files
    under CODE_PATHS differ from it), or None outside a checkout of this project."""
    v = code_version(package_dir)
    return None if v["commit"] is None else v["commit"][:12] + ("-dirty" if v["dirty"] else "")


def version_label(v: Mapping[str, Any] | None) -> str:
    """'vsloco 0.1.0, git 0123456789ab[-dirty]', or NOT_RECORDED."""
    if not v or (v.get("vsloco") is None and v.get("commit") is None):
        return NOT_RECORDED
    text = f"vsloco {v.get('vsloco') or '(version unknown)'}"
    if v.get("commit"):
        text += f", git {v['commit'][:12]}" + ("-dirty" if v.get("dirty") else "")
    return text


def machine() -> dict[str, Any]:
    """{"cpu_model", "cpu_count" (os.cpu_count), "cpus_usable" (this process's affinity)}."""
    model = None
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.split(":")[0].strip() in ("model name", "Model", "cpu model"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu_model": model or platform.processor() or platform.machine() or None,
            "cpu_count": os.cpu_count(), "cpus_usable": usable}


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def _read_json(path: Path) -> dict:
    data = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(data, dict):
        raise ValueError("not a JSON object")
    return data


def record_session(study_dir: Path, argv: Sequence[str], cwd: Path | None = None) -> None:
    """Append this `vsloco study` call to the folder's study.json (claimed already): the command
    (`vsloco` + `argv`), the folder it ran in, the code version, the machine, the start time."""
    path = Path(study_dir) / STUDY_JSON
    data = _read_json(path)
    session = {"command": shlex.join(["vsloco", *argv]), "cwd": str(cwd or Path.cwd()),
               "code": code_version(), "machine": machine(), "started": _now(), "finished": None}
    data[SESSIONS_KEY] = [*data.get(SESSIONS_KEY, []), session]
    write_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def record_finished(study_dir: Path) -> None:
    """Mark the last session of the folder's study.json finished, now."""
    path = Path(study_dir) / STUDY_JSON
    data = _read_json(path)
    if data.get(SESSIONS_KEY):
        data[SESSIONS_KEY][-1]["finished"] = _now()
        write_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


# --------------------------------------------------------------------------- study folders


@dataclass(frozen=True)
class StudyFolder:
    """A finished study folder as the publisher reads it."""

    path: Path
    name: str
    """The study's name (a key of STUDIES)."""
    module: ModuleType
    record: dict
    """Its study.json."""
    page: Path
    """The study's own page in the folder (its module's PAGE)."""
    figures: tuple[Path, ...]
    """Image files at the top of the folder."""


def read_study(folder: Path) -> StudyFolder:
    """The finished study in `folder`, or PublishError naming what is wrong."""
    folder = Path(folder)
    if not folder.is_dir():
        raise PublishError(f"{folder}: not a folder")
    path = folder / STUDY_JSON
    if not path.is_file():
        raise PublishError(f"{folder}: not a study folder (no {STUDY_JSON})")
    try:
        record = _read_json(path)
    except (OSError, ValueError) as exc:
        raise PublishError(f"{path}: cannot be read ({' '.join(str(exc).split())})") from None
    name = record.get("study")
    if name not in STUDIES:
        raise PublishError(f"{folder}: study {name!r} is unknown (known: {', '.join(STUDIES)})")
    module = study_module(name)
    page = folder / module.PAGE
    if not page.is_file():
        raise PublishError(f"{folder}: not a finished {name} study (no {module.PAGE})")
    sessions = record.get(SESSIONS_KEY) or []
    if sessions and not sessions[-1].get("finished"):
        raise PublishError(f"{folder}: its last `vsloco study` (started {sessions[-1].get('started')}) did not "
                           f"finish; run the same command again to finish it")
    figures = tuple(sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in FIGURE_SUFFIXES))
    return StudyFolder(folder, name, module, record, page, figures)


def page_name(study: StudyFolder) -> str:
    """The study's name, with "-seed<N>" when its base seed is not DEFAULT_SEED."""
    seed = (study.record.get("config") or {}).get("seed", DEFAULT_SEED)
    return study.name if seed == DEFAULT_SEED else f"{study.name}-seed{seed}"


def _flat(prefix: str, value: Any, out: dict[str, Any]) -> dict[str, Any]:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = value
    return out


def reconstruct_command(record: Mapping[str, Any]) -> tuple[str, list[str]]:
    """(`vsloco study NAME` with the flags study.json holds, the KEY=VALUE of keys the code now
    lacks): its options, and the base configuration's keys that differ from the defaults of the
    code now (--seed, --duration, --set KEY=VALUE; a default may have changed since). --out,
    --jobs, --engine and the like are not in study.json."""
    from vsloco.studies.config_io import config_to_dict, load_run_config
    argv = ["vsloco", "study", str(record.get("study"))]
    for option, value in sorted((record.get("options") or {}).items()):
        flag = FLAG_OF_OPTION.get(option, f"--{option}")
        if value is True:
            argv.append(flag)
        elif isinstance(value, list):
            argv += [flag, ",".join(map(str, value))]
        else:
            argv += [flag, str(value)]
    saved = _flat("", record.get("config") or {}, {})
    now = _flat("", config_to_dict(load_run_config(None, {})), {})
    gone = []
    for key in sorted(saved):
        value = saved[key] if isinstance(saved[key], str) else json.dumps(saved[key])
        if key not in now:
            gone.append(f"{key}={value}")
        elif json.dumps(saved[key]) != json.dumps(now[key]):
            argv += [f"--{key}", value] if key in ("seed", "duration") else ["--set", f"{key}={value}"]
    return shlex.join(argv), gone


def provenance(study: StudyFolder, page: str) -> dict[str, Any]:
    """The header's facts about `study`, from what its folder records (NOT_RECORDED otherwise)."""
    sessions = study.record.get(SESSIONS_KEY) or []
    last = sessions[-1] if sessions else {}
    meta: dict[str, Any] = {"page": page, "study": study.name, "folder": study.path.name,
                            "published": _now(), "sessions": len(sessions)}
    robot = (study.record.get("config") or {}).get("robot")
    if robot:
        meta["robot"] = robot
    if last:
        meta |= {"command": last.get("command"), "command_note": "recorded at run time",
                 "code": last.get("code"), "finished": last.get("finished"), "date_note": "recorded at run time",
                 "machine": last.get("machine")}
        codes = [s.get("code") or {} for s in sessions]
        meta["codes"] = [c for k, c in enumerate(codes) if c not in codes[:k]]  # every session's, once
        others = sorted({version_label(c) for c in codes[:-1]} - {version_label(last.get("code"))})
        if others:
            meta["resumed_from"] = others
    else:
        try:
            command, gone = reconstruct_command(study.record)
            note = ("reconstructed from study.json: its options, and as --seed, --duration and --set the base "
                    "configuration's keys whose values differ from the code's defaults now (a default may have "
                    "changed since); --out and --jobs not recorded"
                    + (f"; study.json also sets keys the code no longer has: {', '.join(gone)}" if gone else ""))
        except Exception as exc:  # noqa: BLE001 (a record from older code: say so, never guess)
            command, note = None, f"not recorded, and study.json does not rebuild it ({type(exc).__name__})"
        mtime = dt.datetime.fromtimestamp(study.page.stat().st_mtime, dt.timezone.utc)
        meta |= {"command": command, "command_note": note, "code": None, "machine": None,
                 "finished": mtime.strftime("%Y-%m-%d %H:%M UTC"),
                 "date_note": f"modification time of {study.page.name}; the study recorded no date"}
    return meta


# --------------------------------------------------------------------------- staleness

EXPERIMENTS = Path("studies") / "experiments"
"""The studies' own modules (one per study), under the checkout."""
PUBLISHER = "studies/publish.py"
"""This module: it makes no results, so its changes leave pages current."""
_IMPORT = re.compile(r"^\s*from vsloco\.studies\.experiments(?:\.(\w+))? import ([\w, ()]+)", re.M)


ROBOT_FILES = Path("controller") / "robot"
"""The robot files (`vsloco.controller.robots`): a robot's file changes only its own runs."""


def code_paths(study: str | None, top: Path, robot: str | None = None) -> list[str]:
    """git pathspecs of the code the results of `study` (run on `robot`, default the default
    robot) depend on: CODE_PATHS without the other studies' modules in EXPERIMENTS that the
    study's module does not import (followed through their own imports), without PUBLISHER and
    without the other robots' robot files. All of CODE_PATHS but those robot files for an unknown
    study."""
    from vsloco.controller.robots import DEFAULT_ROBOT
    robot = robot or DEFAULT_ROBOT
    others = [f":(exclude){(ROBOT_FILES / p.name).as_posix()}" for p in sorted((top / ROBOT_FILES).glob("*.toml"))
              if p.stem != robot]
    folder = top / EXPERIMENTS
    modules = {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}
    from vsloco.studies.experiments import STUDIES
    own = STUDIES[study][0] if study in STUDIES else None
    if own not in modules:
        return [*CODE_PATHS, *others]  # an unknown study: all the code counts
    needed, todo = set(), [own]
    while todo:
        name = todo.pop()
        if name in needed or name not in modules:
            continue
        needed.add(name)
        for sub, names in _IMPORT.findall((folder / f"{name}.py").read_text(encoding="utf-8")):
            todo += [sub] if sub else [n.strip(" ()") for n in names.split(",")]
    return [*CODE_PATHS, f":(exclude){PUBLISHER}", *others,
            *(f":(exclude){(EXPERIMENTS / m).as_posix()}.py" for m in sorted(modules - needed))]


def _change(made: Mapping[str, Any], now: Mapping[str, Any], study: str | None = None,
            robot: str | None = None) -> tuple[str, str | None]:
    """The state of runs made with the code `made` against the code `now` (see `code_change`)."""
    current = version_label(now)
    if not made.get("commit"):
        return "unknown", "made with code whose version the study folder does not record"
    top = checkout()
    if now.get("commit") is None or top is None:
        return "unknown", (f"made with {version_label(made)}; vsloco now runs outside a git checkout, so "
                           f"whether the code changed since cannot be told")
    known = _git(top, "cat-file", "-e", f"{made['commit']}^{{commit}}")
    if known is None or known.returncode != 0:
        return "unknown", f"made with {version_label(made)}, a commit this checkout does not have ({current} now)"
    diff = _git(top, "diff", "--quiet", made["commit"], "--", *code_paths(study, top, robot))
    if diff is None or diff.returncode not in (0, 1):
        return "unknown", f"made with {version_label(made)}; git cannot compare it with the code now ({current})"
    if diff.returncode == 1:
        return "stale", f"made with {version_label(made)}; the code has changed since (now {current})"
    if made.get("dirty"):
        return "unknown", (f"made with {version_label(made)}: its uncommitted changes were not recorded, so whether "
                           f"the code now ({current}) is the same cannot be told")
    return "current", None


def code_change(meta: Mapping[str, Any], now: Mapping[str, Any] | None = None) -> tuple[str, str | None]:
    """("current" | "stale" | "unknown", the line a page carries at its top, None when current).
    A study resumed with other code holds runs of each session's code: the worst state counts."""
    now = code_version() if now is None else now
    codes = meta.get("codes") or [meta.get("code") or {}]
    states = [_change(made or {}, now, meta.get("study"), meta.get("robot")) for made in codes]
    rank = {"stale": 0, "unknown": 1, "current": 2}
    return min(states, key=lambda state: rank[state[0]])


# --------------------------------------------------------------------------- pages


def default_docs() -> Path:
    """The docs/ folder of the checkout vsloco runs from, else ./docs."""
    top = checkout()
    return (top if top is not None else Path.cwd()) / "docs"


def results_dir(docs: Path) -> Path:
    """docs/results/, made and checked writable, or PublishError."""
    out = Path(docs) / RESULTS_DIR
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise PublishError(f"--docs {docs}: cannot write {out} ({exc.strerror or exc})") from None
    return out


def _write(path: Path, text: str) -> Path:
    """A page written whole, readable by all (a docs site serves it)."""
    write_atomic(path, text)
    path.chmod(0o644)
    return path


def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


STATE_LEAD = {"stale": "Not regenerated since the code changed:",
              "unknown": "Whether the code has changed since cannot be told:"}


def _header(meta: Mapping[str, Any], title: str, state: str, stale: str | None) -> list[str]:
    marker = json.dumps({**meta, "title": title}, sort_keys=True)
    marker = marker.replace("-->", "--\\u003e").replace("<", "\\u003c")  # the comment stays one comment
    lines = [MARK + marker + " -->", title, ""]
    if stale:
        lines += [f"> **{STATE_LEAD[state]}** {stale}. Re-run the study and publish it again.", ""]
    cmd = f"`{meta['command']}`" if meta.get("command") else NOT_RECORDED
    mach = meta.get("machine") or {}
    cpu = NOT_RECORDED
    if mach:
        usable = mach.get("cpus_usable")
        cpu = (f"{mach.get('cpu_model') or 'CPU model not recorded'}, {mach.get('cpu_count')} CPUs"
               + (f" ({usable} usable)" if usable not in (None, mach.get("cpu_count")) else ""))
    code = version_label(meta.get("code"))
    if meta.get("resumed_from"):
        code += f" (resumed: earlier runs made with {', '.join(meta['resumed_from'])})"
    lines += ["| made by | |", "|---|---|",
              f"| command | {_cell(cmd)} ({_cell(meta.get('command_note'))}) |",
              f"| code | {_cell(code)} |",
              f"| finished | {_cell(meta.get('finished') or NOT_RECORDED)} ({_cell(meta.get('date_note'))}) |",
              f"| machine | {_cell(cpu)} |",
              f"| study folder | `{_cell(meta.get('folder'))}` (`{meta.get('study')}` study), "
              f"published {meta.get('published')} |",
              "", END_HEADER]
    return lines


def _split_title(text: str, study: str) -> tuple[str, str]:
    lines = text.splitlines()
    first = next((k for k, line in enumerate(lines) if line.strip()), None)
    if first is not None and lines[first].startswith("# "):
        return lines[first], "\n".join(lines[first + 1:]).strip("\n")
    return f"# The {study} study", text.strip("\n")


def _body(text: str, study: StudyFolder, page: str) -> str:
    """The study's page with its figure links pointing into results/<page>/, and the figures it
    does not link listed at its end."""
    names = {p.name for p in study.figures}
    linked: set[str] = set()

    def relink(m: re.Match) -> str:
        target = m.group(2)
        name = Path(target).name
        if "://" in target or name not in names or (study.path / target).resolve() != (study.path / name).resolve():
            return m.group(0)
        linked.add(name)
        return f"{m.group(1)}{page}/{name}{m.group(3)}"

    body = LINK.sub(relink, text)
    rest = [p.name for p in study.figures if p.name not in linked]
    if rest:
        body += "\n\n## Figures\n\n" + "\n\n".join(f"![{Path(n).stem}]({page}/{n})" for n in rest)
    return body + "\n"


def write_page(study: StudyFolder, out: Path, page: str, now: Mapping[str, Any] | None = None) -> Path:
    """results/<page>.md and results/<page>/ (its figures) from `study`; returns the page."""
    fig_dir = out / page
    fig_dir.mkdir(exist_ok=True)
    keep = {p.name for p in study.figures}
    for old in fig_dir.iterdir():
        if old.is_file() and old.name not in keep:
            old.unlink()
    for fig in study.figures:
        shutil.copyfile(fig, fig_dir / fig.name)
    title, body = _split_title(study.page.read_text(encoding="utf-8"), study.name)
    meta = provenance(study, page)
    state, stale = code_change(meta, now)
    text = "\n".join(_header(meta, title, state, stale)) + "\n" + _body(body, study, page)
    return _write(out / f"{page}.md", text)


def read_page(path: Path) -> tuple[dict, str] | None:
    """(provenance, body after the header) of a published page, or None (not one of ours)."""
    text = path.read_text(encoding="utf-8")
    first, _, rest = text.partition("\n")
    if not first.startswith(MARK) or END_HEADER not in rest:
        return None
    try:
        meta = json.loads(first[len(MARK):].removesuffix(" -->"))
    except ValueError:
        return None
    return meta, rest.split(END_HEADER + "\n", 1)[1] if END_HEADER + "\n" in rest else ""


def pages(out: Path) -> list[tuple[Path, dict, str]]:
    """The published pages in results/ `out`, by name."""
    found = []
    for path in sorted(out.glob("*.md"), key=lambda p: p.stem):
        if path.name != INDEX_NAME and (read := read_page(path)) is not None:
            found.append((path, *read))
    return found


def restamp(out: Path, now: Mapping[str, Any] | None = None) -> list[tuple[str, str, str | None]]:
    """Rewrite every page's header with its state against the code now, then the index;
    [(page, state, line)]."""
    now = code_version() if now is None else now
    states = []
    for path, meta, body in pages(out):
        state, line = code_change(meta, now)
        title = meta.pop("title", f"# {meta.get('page')}")
        text = "\n".join(_header(meta, title, state, line)) + "\n" + body
        if text != path.read_text(encoding="utf-8"):
            _write(path, text)
        states.append((path.stem, state, line))
    write_index(out, {p: s for p, s, _ in states})
    return states


def write_index(out: Path, states: Mapping[str, str]) -> Path:
    """results/index.md: one row per page."""
    rows = []
    for path, meta, _ in pages(out):
        cmd = NOT_RECORDED
        if meta.get("command"):
            rebuilt = "reconstructed" in (meta.get("command_note") or "")
            cmd = f"`{meta['command']}`" + (" (reconstructed)" if rebuilt else "")
        rows.append(f"| [{path.stem}]({path.name}) | {meta.get('study')} | {_cell(cmd)} | "
                    f"{_cell(version_label(meta.get('code')))} | {_cell(meta.get('finished') or NOT_RECORDED)} | "
                    f"{states.get(path.stem, '-')} |")
    text = "\n".join([
        "# Results", "",
        "Each page was written from a finished study folder by `vsloco study NAME --publish` or "
        "`vsloco report FOLDER` (`vsloco.studies.publish`), not by hand; its header says the command, "
        "the code version, the date and the machine. State: current (the code folders are as at the "
        "recorded commit), stale (the code has changed since: the page says so at its top), unknown "
        "(the page says why it cannot be told).", "",
        "| page | study | command | code | finished | state |", "|---|---|---|---|---|---|", *rows, ""])
    return _write(out / INDEX_NAME, text)


def publish(folders: Sequence[Path], docs: Path, page: str | None = None,
            log: Callable[[str], None] = print) -> list[Path]:
    """Publish each finished study folder into docs/results/ (all are checked before any is
    written), then re-stamp every page and rewrite the index. Raises PublishError."""
    if page is not None and (len(folders) != 1 or not PAGE_NAME.fullmatch(page) or page == "index"):
        raise PublishError(f"--page {page!r}: one folder at a time, a name of a-z, 0-9, - and _ (not 'index')"
                           if len(folders) == 1 else "--page: only with one study folder")
    studies = [read_study(f) for f in folders]
    names = [page or page_name(s) for s in studies]
    for k, name in enumerate(names):
        if name in names[:k]:
            raise PublishError(f"{folders[names.index(name)]} and {folders[k]} would both be results/{name}.md; "
                               f"publish one of them with --page NAME")
    out = results_dir(docs)
    now = code_version()
    written = [write_page(s, out, name, now) for s, name in zip(studies, names)]
    for path in written:
        log(f"published {path}")
    for name, state, line in restamp(out, now):
        if state != "current":
            log(f"{name}: {state}: {line}")
    log(f"index: {out / INDEX_NAME}")
    return written


def check(docs: Path) -> list[tuple[str, str, str | None]]:
    """[(page, state, line)] of every page in docs/results/ against the code now; writes nothing."""
    now = code_version()
    return [(path.stem, *code_change(meta, now)) for path, meta, _ in pages(Path(docs) / RESULTS_DIR)]
