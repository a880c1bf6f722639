"""Why runs fall: the fall report (`vsloco.sim.falls`) of every fallen run under some folders,
and the table of causes, as `falls.md` / `falls.json`.

`vsloco falls DIR...`: each DIR is a run folder (log.npz, summary.json) or a folder holding run
folders at any depth (a sweep). A run counts as fallen when its summary says so; its report is
recomputed from its log (so folders written before the report existed work too).
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Iterable

from vsloco.sim.falls import CAUSES, fall_report
from vsloco.sim.runlog import LOG_NAME, SUMMARY_NAME, jsonable, load_log, load_summary

FALLS_MD, FALLS_JSON = "falls.md", "falls.json"


def run_folders(dirs: Iterable[Path]) -> list[Path]:
    """Run folders (holding log.npz and summary.json) at or under `dirs`, sorted, each once."""
    found: set[Path] = set()
    for d in dirs:
        d = Path(d)
        for log in ([d / LOG_NAME] if (d / LOG_NAME).is_file() else sorted(d.glob(f"**/{LOG_NAME}"))):
            if (log.parent / SUMMARY_NAME).is_file():
                found.add(log.parent.resolve())
    return sorted(found)


def mode_label(summary: dict, log: dict) -> str:
    """The run's mode, with ", no adaptation" when touchdown adaptation was off."""
    cfg = log.get("meta", {}).get("config", {})
    adapt = cfg.get("planner", {}).get("touchdown_adaptation", True)
    return str(summary.get("mode", "?")) + ("" if adapt else ", no adaptation")


def collect(dirs: Iterable[Path]) -> dict:
    """{"runs": per run {run, mode, fell, report}, "n_runs": by mode} of the runs under `dirs`.
    A damaged log or summary is a `runlog.DamagedFileError` naming it (no report leaves it out)."""
    rows, n_runs = [], Counter()
    for run in run_folders(dirs):
        summary = load_summary(run / SUMMARY_NAME)  # a damaged file: DamagedFileError naming it
        log = load_log(run / LOG_NAME)
        mode = mode_label(summary, log)
        n_runs[mode] += 1
        if summary.get("fell"):
            tau_c = log.get("meta", {}).get("config", {}).get("stiffness_qp", {}).get("tau_c_leg")
            rep = fall_report(log, **({"tau_c_leg": tau_c} if tau_c else {}))
            if not rep:  # an empty log (stopped during set-up): nothing to report
                continue
            rows.append({"run": str(run), "mode": mode, "report": rep})
    return {"runs": rows, "n_runs": dict(n_runs)}


def _count_table(rows: list[dict], modes: list[str], key: str, values: list[str], title: str) -> list[str]:
    out = [f"| {title} | " + " | ".join(modes) + " |", "|---|" + "---|" * len(modes)]
    for v in values:
        cells = [str(sum(1 for r in rows if r["mode"] == m and (r["report"].get(key) or "none") == v))
                 for m in modes]
        out.append(f"| {v} | " + " | ".join(cells) + " |")
    return out


def falls_markdown(data: dict) -> str:
    """Counts by cause, by first leg to lose support and by phase at that loss, per mode, then
    one line per fallen run."""
    rows, n_runs = data["runs"], data["n_runs"]
    modes = sorted(n_runs)
    fell = Counter(r["mode"] for r in rows)
    lines = ["# Why runs fall", "",
             "Fall reports (`vsloco.sim.falls`) of " + ", ".join(
                 f"{m}: {fell[m]} of {n_runs[m]} runs fell" for m in modes) + ".", ""]
    lines += _count_table(rows, modes, "cause", list(CAUSES), "cause") + [""]
    legs = sorted({r["report"].get("first_leg_unloaded") or "none" for r in rows})
    lines += _count_table(rows, modes, "first_leg_unloaded", legs, "first leg to lose support") + [""]
    phases = sorted({r["report"].get("phase_at_unloading") or "none" for r in rows})
    lines += _count_table(rows, modes, "phase_at_unloading", phases, "phase at that loss") + [""]
    lines += ["| run | mode | cause | first leg unloaded | s before fall | phase | swing leg | "
              "tracking RMS [rad] | max tracking error before the loss [rad] | max tau/tau_c before the loss | "
              "min tank [J] | solver failures |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    for r in rows:
        rep = r["report"]
        tank = rep.get("tank_min_J")
        lines.append(" | ".join([
            f"| {Path(r['run']).name}", r["mode"], rep.get("cause", "-"), rep.get("first_leg_unloaded") or "none",
            f(rep.get("unloaded_before_fall_s"), ".2f"), rep.get("phase_at_unloading", "-"),
            rep.get("swing_leg_at_unloading") or "none", f(rep.get("tracking_rms_rad"), ".3f"),
            f(rep.get("tracking_max_lead_up_rad"), ".3f"), f(rep.get("torque_ratio_max_lead_up"), ".2f"),
            f(min(tank), ".2f") if tank else "-", str(rep.get("solver_failures_in_window", "-"))]) + " |")
    return "\n".join(lines) + "\n"


def write_falls(dirs: Iterable[Path], out_dir: Path, log=print, data: dict | None = None) -> dict:
    """Write falls.md and falls.json for the runs under `dirs` (or their `collect` data) into
    `out_dir`; returns the data."""
    data = collect(dirs) if data is None else data
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / FALLS_JSON).write_text(json.dumps(jsonable(data), indent=2) + "\n", encoding="utf-8")
    text = falls_markdown(data)
    (out_dir / FALLS_MD).write_text(text, encoding="utf-8")
    log(text)
    log(f"wrote {out_dir / FALLS_MD} and {out_dir / FALLS_JSON}")
    return data
