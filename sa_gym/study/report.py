"""The study report over every participant of a study folder: ``sa-gym study report DIR``.

:func:`study_report` reads every ``DIR/<participant>/results.json`` (folders without one are
skipped; participants run with different protocols are refused) and writes ``report.json``,
``report.md`` and the box plots into ``DIR`` (atomically).

* **Values per participant.** Practice trials are left out. A participant's value of a metric
  in a condition is the mean over that condition's trials (the success rate for ``success``);
  missing values (a cycle never started) are left out of the mean. Every statistic is over
  participants (one value per participant and condition), as in the guidance study where a
  novice is one unit.
* **Summaries** per condition: median, quartiles, mean, n (:func:`~sa_gym.evaluation.stats.summarize`).
* **Statistics** of every condition against the protocol's ``reference`` condition, per metric
  (:func:`~sa_gym.evaluation.stats.compare`): two-sided Mann-Whitney U with Cliff's delta,
  two-sided Wilcoxon signed-rank paired by participant with the matched-pairs rank-biserial
  correlation, Cohen's d; negative effects mean the condition is lower than the reference
  (for times, actions, errors, collisions and effort: better). ``better``: the condition's median
  is lower (higher for the success rate, :data:`HIGHER_IS_BETTER`) and both p-values are below
  ``alpha`` (``x_better`` of ``compare`` is the lower-is-better reading).
* **Carry-over check**: the reference metric by condition position (first vs second ...).
* **Questionnaire**: the raw NASA-TLX per condition with the same statistics when people
  answered it; otherwise the report says it was skipped (simulated participants).
* **Figures** (Fig. 8 style, PNG): ``study_metrics.png`` -- a box plot per metric over the
  conditions (the excavator: Fig. 8a/8b's completion time, actions, erroneous actions);
  excavator ``study_cycles.png`` -- per cycle (Fig. 8c).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sa_gym._io import atomic_write, format_table, save_figure, write_json
from sa_gym.evaluation.stats import compare, summarize
from sa_gym.study.runner import PARTICIPANT_FILE, RESULTS_FILE

__all__ = ["EXCAVATOR_METRICS", "HIGHER_IS_BETTER", "INDOOR_METRICS", "format_report", "participant_values", "study_report"]

#: excavator metrics of the report (the Fig. 8 measures, whole task) and their labels
EXCAVATOR_METRICS: dict[str, str] = {"completion_time": "completion time (s)", "n_actions": "lever actions",
                                     "n_errors": "erroneous actions", "success": "success rate"}
#: indoor metrics of the report and their labels
INDOOR_METRICS: dict[str, str] = {"success": "success rate", "time_s": "time (s)", "collisions": "collisions",
                                  "effort": "effort (stick units x steps)", "path_m": "path (m)",
                                  "alpha": "mean alpha"}
_CYCLE_METRICS = ("completion_time", "n_actions", "n_errors")
#: metrics where a higher value is better (``better`` of the statistics reads them that way)
HIGHER_IS_BETTER = frozenset({"success"})


def _mean(values: Sequence[Any]) -> float | None:
    v = [float(x) for x in values if x is not None and np.isfinite(float(x))]
    return float(np.mean(v)) if v else None


def participant_values(results: Sequence[Mapping[str, Any]], conditions: Sequence[str], metrics: Sequence[str],
                       n_cycles: int = 0) -> dict[str, Any]:
    """``{condition: {metric: [value per participant]}}`` (participants in the given order,
    ``None`` where a participant has no analysed trial of the condition), plus per cycle
    ``cycle{k}/{metric}`` entries for ``k < n_cycles`` (excavator). ``results`` are the
    participants' ``results.json`` dicts."""
    out: dict[str, Any] = {c: {} for c in conditions}
    for c in conditions:
        per = [[t for t in r["trials"] if t["condition"] == c and t["kind"] == "trial"] for r in results]
        for m in metrics:
            out[c][m] = [_mean([float(t["metrics"][m]) if t["metrics"].get(m) is not None else None for t in ts])
                         for ts in per]
        for k in range(n_cycles):
            for m in _CYCLE_METRICS:
                out[c][f"cycle{k + 1}/{m}"] = [_mean([t["metrics"]["per_cycle"][m][k] for t in ts]) for ts in per]
    return out


def _compare(x, y, metric: str, alpha: float) -> dict[str, Any]:
    r = compare(x, y, alpha=alpha)
    if metric in HIGHER_IS_BETTER:
        mx, my = r["x"]["median"], r["y"]["median"]
        r["better"] = bool(mx is not None and my is not None and mx > my and r["mann_whitney"]["p"] < alpha
                           and r["wilcoxon"]["p"] < alpha)
    else:
        r["better"] = r["x_better"]
    return r


def _load(study_dir: Path) -> list[dict[str, Any]]:
    rows = []
    for sub in sorted(p for p in study_dir.iterdir() if p.is_dir() and not p.name.startswith(("_", "."))):
        res, part = sub / RESULTS_FILE, sub / PARTICIPANT_FILE
        if not (res.exists() and part.exists()):
            continue
        r = json.loads(res.read_text(encoding="utf-8"))
        r["protocol"] = json.loads(part.read_text(encoding="utf-8"))["protocol"]
        rows.append(r)
    return rows


def study_report(study_dir: str | os.PathLike, *, alpha: float = 0.05, figures: bool = True) -> dict[str, Any]:
    """Aggregate every participant of ``study_dir`` (module docstring); returns the
    ``report.json`` dict and writes ``report.json``, ``report.md`` and the PNGs there."""
    from sa_gym.study.protocol import parse_protocol

    d = Path(study_dir)
    if not d.is_dir():
        raise FileNotFoundError(f"study folder {str(d)!r} does not exist; run `sa-gym study run PROTOCOL "
                                f"--participant ID --out {d}` first")
    results = _load(d)
    if not results:
        raise ValueError(f"study folder {str(d)!r} holds no participant (no <ID>/{RESULTS_FILE}); run "
                         f"`sa-gym study run PROTOCOL --participant ID --out {d}` first")
    src = results[0]["protocol"]
    for r in results[1:]:
        if r["protocol"] != src:
            raise ValueError(f"participant {r['participant']!r} was run with a different protocol than "
                             f"{results[0]['participant']!r}; a report aggregates one protocol: move it to "
                             "another study folder")
    proto = parse_protocol(src)
    conds = list(proto.condition_names)
    metrics = EXCAVATOR_METRICS if proto.kind == "excavator" else INDOOR_METRICS
    n_cycles = int(proto.env_kwargs.get("n_cycles", 2)) if proto.kind == "excavator" else 0
    values = participant_values(results, conds, list(metrics), n_cycles)
    keys = list(metrics) + [f"cycle{k + 1}/{m}" for k in range(n_cycles) for m in _CYCLE_METRICS]
    ref = proto.reference
    stats = {f"{c}_vs_{ref}": {m: _compare(values[c][m], values[ref][m], m, alpha) for m in keys}
             for c in conds if c != ref}
    summary = {c: {m: summarize(values[c][m]) for m in keys} for c in conds}
    # carry-over: the first metric by position in the order
    first = next(iter(metrics))
    by_pos: dict[str, list] = {}
    for r in results:
        for pos, c in enumerate(r["order"]):
            v = _mean([t["metrics"].get(first) for t in r["trials"] if t["condition"] == c and t["kind"] == "trial"])
            by_pos.setdefault(f"position{pos + 1}", []).append(v)
    kinds = sorted({json.dumps(r["operator"], sort_keys=True) for r in results})
    tlx_vals = {c: [(r.get("questionnaire", {}).get(c) or {}).get("raw_tlx") for r in results] for c in conds}
    has_tlx = any(v is not None for vs in tlx_vals.values() for v in vs)
    tlx: dict[str, Any]
    if has_tlx:
        tlx = {"summary": {c: summarize(tlx_vals[c]) for c in conds}, "values": tlx_vals,
               "stats": {f"{c}_vs_{ref}": compare(tlx_vals[c], tlx_vals[ref], alpha=alpha) for c in conds if c != ref}}
    else:
        notes = sorted({str(r.get("questionnaire_note")) for r in results})
        tlx = {"note": ("not collected: " + "; ".join(notes)) if proto.questionnaire else "not in the protocol"}
    report: dict[str, Any] = {
        "protocol": src, "study_dir": str(d), "alpha": float(alpha),
        "participants": [r["participant"] for r in results],
        "complete": {r["participant"]: bool(r["complete"]) for r in results},
        "orders": {r["participant"]: r["order"] for r in results},
        "operators": [json.loads(k) for k in kinds],
        "trials_per_participant": {r["participant"]: sum(t["kind"] == "trial" for t in r["trials"]) for r in results},
        "conditions": conds, "reference": ref, "metrics": keys, "labels": dict(metrics),
        "values": values, "summary": summary, "stats": stats,
        "by_position": {k: summarize(v) for k, v in by_pos.items()}, "by_position_metric": first,
        "questionnaire": tlx,
        "time_limit_s": next((t["metrics"]["time_limit_s"] for r in results for t in r["trials"]
                              if "time_limit_s" in t["metrics"]), None),
    }
    if figures:
        report["figures"] = _figures(d, report, proto.kind, n_cycles)
    write_json(d / "report.json", report)
    atomic_write(d / "report.md", format_report(report))
    return report


def _fmt(s: Mapping[str, Any], digits: int = 1) -> str:
    if s["median"] is None:
        return "-"
    return f"{s['median']:.{digits}f} [{s['q1']:.{digits}f}, {s['q3']:.{digits}f}]"


def _p(p: float) -> str:
    return "nan" if p is None or not np.isfinite(p) else (f"{p:.2g}" if p >= 1e-4 else f"{p:.1e}")


def format_report(report: Mapping[str, Any]) -> str:
    """The Markdown of a :func:`study_report` dict."""
    src, conds, ref = report["protocol"], report["conditions"], report["reference"]
    n = len(report["participants"])
    done = sum(report["complete"].values())
    ops = ", ".join(("simulated " + o.get("profile", "?")) if o.get("kind") == "simulated" else
                    f"{o.get('kind')} ({o.get('device', '-')})" for o in report["operators"])
    lines = [f"# User study `{src['name']}`", ""]
    if src.get("description"):
        lines += [src["description"], ""]
    lines += [f"{n} participants ({done} complete; operators: {ops}); env `{src['env']}`; conditions "
              f"{', '.join(f'`{c}`' for c in conds)} in a balanced Latin-square order; "
              f"{src['trials_per_condition']} analysed trials per condition after "
              f"{src.get('practice_trials', 0)} practice trial(s). A participant's value is the mean over their "
              "trials of a condition; every statistic is over participants.", ""]
    labels = report["labels"]
    lines += ["## Per condition: median [Q1, Q3] over participants", ""]
    head = ["condition"] + [labels.get(m, m) for m in report["metrics"] if "/" not in m]
    rows = [[c] + [_fmt(report["summary"][c][m], 2 if m in ("success", "alpha") else 1)
                   for m in report["metrics"] if "/" not in m] for c in conds]
    lines += [format_table(head, rows), ""]
    cyc = [m for m in report["metrics"] if "/" in m]
    if cyc:
        lines += ["## Per cycle: median [Q1, Q3] over participants", ""]
        cycles = sorted({m.split("/")[0] for m in cyc})
        base = sorted({m.split("/")[1] for m in cyc}, key=list(labels).index)
        rows = [[c, k[-1]] + [_fmt(report["summary"][c][f"{k}/{m}"]) for m in base] for c in conds for k in cycles]
        lines += [format_table(["condition", "cycle"] + [labels[m] for m in base], rows), ""]
    lines += ["## Statistics", "",
              f"Each condition against `{ref}`: two-sided Mann-Whitney U (unpaired) and Wilcoxon signed-rank "
              "(paired by participant); Cliff's delta (= rank-biserial of U), matched-pairs rank-biserial r, "
              f"Cohen's d; negative = lower than `{ref}`. better: lower median (higher for the success rate) and "
              f"both p < {report['alpha']}.", ""]
    rows = []
    for key, per in report["stats"].items():
        for m, r in per.items():
            rows.append([key, m, _fmt(r["x"], 2), _fmt(r["y"], 2), f"{r['mann_whitney']['u']:.1f}",
                         _p(r["mann_whitney"]["p"]), _p(r["wilcoxon"]["p"]), f"{r['wilcoxon']['n_pairs']}",
                         f"{r['cliffs_delta']:+.2f}", f"{r['wilcoxon']['rank_biserial']:+.2f}",
                         f"{r['cohens_d']:+.2f}", "yes" if r["better"] else "no"])
    lines += [format_table(["comparison", "metric", "condition", ref, "MW U", "MW p", "Wilcoxon p", "pairs",
                            "Cliff's delta", "paired r", "Cohen's d", "better"], rows), ""]
    m = report["by_position_metric"]
    lines += [f"## Order (carry-over check): {labels.get(m, m)} by position in the order", "",
              format_table(["position", "median [Q1, Q3]", "n"],
                           [[k[-1], _fmt(s, 2), s["n"]] for k, s in report["by_position"].items()]), ""]
    q = report["questionnaire"]
    lines += ["## NASA-TLX (raw)", ""]
    if "note" in q:
        lines += [f"NASA-TLX {q['note']}.", ""]
    else:
        lines += [format_table(["condition", "raw TLX median [Q1, Q3]", "n"],
                               [[c, _fmt(q["summary"][c]), q["summary"][c]["n"]] for c in conds]), ""]
        for key, r in q["stats"].items():
            lines.append(f"- {key}: Mann-Whitney p {_p(r['mann_whitney']['p'])}, Wilcoxon p "
                         f"{_p(r['wilcoxon']['p'])}, Cliff's delta {r['cliffs_delta']:+.2f}")
        lines.append("")
    incomplete = [p for p, ok in report["complete"].items() if not ok]
    if incomplete:
        lines += [f"Incomplete participants (their finished trials are included): {', '.join(incomplete)}.", ""]
    for f in report.get("figures", []):
        lines.append(f"![{f}]({f})")
    return "\n".join(lines).rstrip() + "\n"


def _figures(d: Path, report: Mapping[str, Any], kind: str, n_cycles: int) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sa_gym.evaluation.stats import _clean

    conds, values, labels = report["conditions"], report["values"], report["labels"]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    def box(ax, data, names, colour_index):
        data = [_clean(v) for v in data]
        bp = ax.boxplot([v if v.size else [np.nan] for v in data], patch_artist=True, widths=0.6)
        ax.set_xticks(range(1, len(names) + 1), names, fontsize=8)
        for i, patch in zip(colour_index, bp["boxes"]):
            patch.set_facecolor(colours[i % len(colours)])
            patch.set_alpha(0.6)

    names = []
    ms = [m for m in labels if m != "success"]
    fig, axes = plt.subplots(1, len(ms), figsize=(3.6 * len(ms), 3.8), squeeze=False)
    for ax, m in zip(axes[0], ms):
        box(ax, [values[c][m] for c in conds], conds, range(len(conds)))
        ax.set_ylabel(labels[m])
        ax.set_title(labels[m] + (" (Fig. 8a/b)" if kind == "excavator" else ""), fontsize=9)
        if m == "completion_time" and report.get("time_limit_s"):
            ax.axhline(report["time_limit_s"], color="r", ls=":", lw=1, label="time limit (failure)")
            ax.legend(fontsize=7)
    fig.suptitle(f"{report['protocol']['name']}: per participant, {len(report['participants'])} participants",
                 fontsize=10)
    fig.tight_layout()
    names.append("study_metrics.png")
    save_figure(fig, d / names[-1], dpi=90)
    if n_cycles:
        fig, axes = plt.subplots(1, len(_CYCLE_METRICS), figsize=(4.2 * len(_CYCLE_METRICS), 3.8))
        for ax, m in zip(axes, _CYCLE_METRICS):
            data, lab, col = [], [], []
            for k in range(n_cycles):
                for i, c in enumerate(conds):
                    data.append(values[c][f"cycle{k + 1}/{m}"])
                    lab.append(f"{c}\nc{k + 1}")
                    col.append(i)
            box(ax, data, lab, col)
            ax.set_ylabel(labels[m] + " per cycle")
            ax.set_title(f"Fig. 8c: {labels[m]}, cycle by cycle", fontsize=9)
        fig.tight_layout()
        names.append("study_cycles.png")
        save_figure(fig, d / names[-1], dpi=90)
    return names
