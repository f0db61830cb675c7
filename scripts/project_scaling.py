"""Project a finished ``sa-gym reproduce`` run onto a Ray cluster from its measured units.

Every stage of ``sa-gym reproduce`` writes ``<stage>/units.json``: what it ran on its executor
(one record per ``Executor.map``, each unit's own duration and peak memory) and its whole
duration; the rest of the stage ran on the driver. This script prints what each kind of unit
cost (count, median and range of the durations, peak memory of a worker), then schedules the
units onto ``nodes x cores`` and prints the projected wall time of every stage and of the
whole run.

Model (stated in the output too):

* the stages run one after the other, as ``reproduce`` does; inside a stage its driver part
  (stage duration minus the time of its maps) stays serial and its maps run in turn;
* a map's units are scheduled longest first onto the free slots (a unit that declares
  ``num_cpus=c`` takes ``c`` cores; a node of ``C`` cores holds ``C // c`` such units), and
  each unit lasts what it lasted in the measured run;
* Ray adds its start once and ``--task-overhead-ms`` per unit (``scripts/bench_executors.py``
  measures both on this machine), the per-task cost paid by the driver for every unit; a
  Ray Tune trial (the sweeps) holds its slot ``--tune-trial-s`` longer than its own work (it
  starts a worker of its own: 8.0-8.6 s per trial in the segmentation sweeps measured here);
* a stage's maps are also projected one by one (``--out``: ``stages[].maps``), so a stage's
  part, such as the indoor RL seeds, can be added to or taken from a projection;
* the RL stage's seeds cost what their own files say (pretraining plus training, so a seed
  reused by a resumed run still counts what it cost), and larger studies repeat the measured
  seeds of each condition (``--rl-seeds``) and scale each assistance cell by the seeds per cell
  (``--assistance-seeds``; a cell is that many episodes of every task).
  An RL stage still training (or interrupted) is costed from the seeds it has finished in
  its ``.rl.partial`` folder, and flagged.

The column "model as run" schedules the run as it ran (its cores, ``--measured-cores``, by
default the driver machine's; a local executor's workers): beside the measured duration it
checks the model. A stage resumed from an earlier attempt is flagged: its measured duration
is the last attempt's, its units every attempt's, so the two do not compare. The RL seeds and the assistance cells of a
larger study are projected onto the measured cores too, in the same column.

    python scripts/project_scaling.py RUN_DIR [--cores-per-node 16] [--nodes 1 8 64]
        [--rl-seeds 50] [--assistance-seeds 30] [--out projection.json]
"""

from __future__ import annotations

import argparse
import heapq
import itertools
import json
import math
import sys
from pathlib import Path

from sa_gym._io import atomic_write

STAGE_ORDER = ("demos", "paper_tables", "segmentation", "assistance", "guidance", "introspection", "rl")


def read_json(path: Path):
    return json.loads(path.read_text()) if path.exists() else None


def makespan(durations, slots: int) -> float:
    """Longest-first list scheduling of ``durations`` onto ``slots`` identical slots."""
    if not durations:
        return 0.0
    loads = [0.0] * min(slots, len(durations))
    heapq.heapify(loads)
    for d in sorted(durations, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + d)
    return max(loads)


def rl_seed_costs(stage_dir: Path) -> tuple[dict[str, dict[str, list[float]]], int]:
    """The RL seeds' costs (pretraining plus training seconds, from the seeds' own files), by
    recipe family (``excavator``, ``indoor``: one ``train_runs`` map each) and condition; and how
    many seeds the last attempt reused from an earlier one."""
    out: dict[str, dict[str, list[float]]] = {}
    reused = 0
    for cond in sorted(p for p in stage_dir.iterdir() if p.is_dir()):
        costs = []
        for seed in sorted(cond.glob("seed_*"), key=lambda p: int(p.name.split("_")[1])):
            r = read_json(seed / "result.json")
            if r is not None and r.get("wall_seconds") is not None:
                costs.append(float(r["wall_seconds"]) + float((r.get("pretrain") or {}).get("seconds") or 0.0))
        summary = read_json(cond / "summary.json") or {}
        reused += sum(1 for v in (summary.get("seeds") or {}).values() if v.get("skipped"))
        if costs:
            out.setdefault(cond.name.split("_")[0], {})[cond.name] = costs
    return out, reused


def _repeat_seeds(families, n: int):
    """Every condition's measured seed costs repeated (cyclically) to ``n`` seeds."""
    return {f: {k: list(itertools.islice(itertools.cycle(v), n)) for k, v in conds.items()}
            for f, conds in families.items()}


def stage_maps(run: Path, name: str, *, rl_seeds: int | None, assistance_seeds: int | None,
               tune_trial_s: float = 0.0):
    """``(driver seconds, [(map desc, cores per unit, [unit seconds], workers)], note, resumed)``
    of one stage (``None`` when the stage has no finished record). An RL stage still training
    (or interrupted) is costed from the seeds it finished so far, in its ``.rl.partial``
    folder, with no driver part."""
    rec = read_json(run / name / "units.json")
    marker = read_json(run / name / "done.json")
    if name == "rl" and (rec is None or marker is None) and (run / ".rl.partial").is_dir():
        families, _ = rl_seed_costs(run / ".rl.partial")
        if not families:
            return None
        done = ", ".join(f"{k}: {len(v)}" for conds in families.values() for k, v in conds.items())
        note = f"still training, from the seeds finished so far ({done})"
        if rl_seeds:
            families = _repeat_seeds(families, rl_seeds)
            note += f"; {rl_seeds} seeds per condition (the measured seeds repeated)"
        return 0.0, [(f"{f} seeds", 1, [t for v in conds.values() for t in v], None)
                     for f, conds in families.items()], note, 0
    if rec is None or marker is None:
        return None

    def cores(m):
        return max(1, math.ceil(float(m["resources"].get("num_cpus", 1))))

    def costs(m):  # a Ray Tune trial also starts its own worker: its slot is held longer than the unit runs
        extra = tune_trial_s if m["executor"] == "ray tune" else 0.0
        return [t + extra for t in m["unit_s"] if t is not None]

    maps = [(m["desc"] or m["function"], cores(m), costs(m), m.get("workers")) for m in rec["maps"]]
    driver = max(rec["duration_s"] - sum(m["wall_s"] for m in rec["maps"]), 0.0)
    resumed = sum(int(m.get("resumed", 0)) for m in rec["maps"])
    note = ""
    if name == "rl":
        families, resumed = rl_seed_costs(run / name)
        seed_maps = [m for m in rec["maps"] if m["function"].endswith("._seed_unit")]
        c = max((cores(m) for m in seed_maps), default=1)
        workers = {m.get("workers") for m in seed_maps}
        w = workers.pop() if len(workers) == 1 else None
        if rl_seeds:
            families = _repeat_seeds(families, rl_seeds)
            note = f"{rl_seeds} seeds per condition (the measured seeds repeated)"
        others = [entry for entry, m in zip(maps, rec["maps"]) if not m["function"].endswith("._seed_unit")]
        maps = others + [(f"{f} seeds", c, [t for v in conds.values() for t in v], w) for f, conds in families.items()]
        note = note or ", ".join(f"{k}: {len(v)} seeds" for conds in families.values() for k, v in conds.items())
    if name == "assistance" and assistance_seeds:
        n = int(marker["params"]["n_seeds"])
        cells = [m["function"].endswith("._cell_unit") for m in rec["maps"]]
        maps = [(d, c, [t * assistance_seeds / n for t in ts] if cell else ts, w)
                for (d, c, ts, w), cell in zip(maps, cells)]
        note = f"{assistance_seeds} seeds per cell (measured at {n}, cells scaled linearly)"
    return driver, maps, note, resumed


def unit_costs(run: Path) -> list[dict]:
    """What each kind of unit of a finished run cost: per stage and unit function (maps of the
    same function and description pooled, the RL seeds per condition from their own files),
    the count, the median and range of the durations and the largest peak resident memory
    of a process that ran one."""
    rows = []
    for name in STAGE_ORDER:
        rec = read_json(run / name / "units.json")
        if rec is None or read_json(run / name / "done.json") is None:
            if name == "rl" and (run / ".rl.partial").is_dir():  # still training: the seeds so far
                rec = {"maps": []}
            else:
                continue
        groups: dict[tuple, dict] = {}
        for m in rec["maps"]:
            key = (m["function"].rsplit(".", 1)[-1], m["desc"] or "", m["executor"])
            g = groups.setdefault(key, {"stage": name, "unit": key[0], "desc": key[1], "executor": key[2],
                                        "num_cpus": m["resources"].get("num_cpus", m["resources"].get("cpu", 1)),
                                        "seconds": [], "peak_rss_mb": []})
            g["seconds"] += [t for t in m["unit_s"] if t is not None]
            g["peak_rss_mb"] += [r for r in (m.get("peak_rss_mb") or []) if r]
        if name == "rl":  # a reused seed's unit lasted nothing: its files hold what it cost
            seed_groups = [k for k in groups if k[0] == "_seed_unit"]
            rss = [r for k in seed_groups for r in groups.pop(k)["peak_rss_mb"]]
            folder = run / name if (run / name / "done.json").exists() else run / ".rl.partial"
            for conds in rl_seed_costs(folder)[0].values():
                for cond, costs in conds.items():
                    groups[(cond,)] = {"stage": name, "unit": "_seed_unit", "desc": f"{cond} seeds",
                                       "executor": "", "num_cpus": 1, "seconds": costs, "peak_rss_mb": rss}
        for g in groups.values():
            ts = sorted(g.pop("seconds"))
            rss = g.pop("peak_rss_mb")
            if not ts:
                continue
            rows.append({**g, "count": len(ts), "median_s": ts[len(ts) // 2] if len(ts) % 2
                         else (ts[len(ts) // 2 - 1] + ts[len(ts) // 2]) / 2, "min_s": ts[0], "max_s": ts[-1],
                         "peak_rss_mb": max(rss) if rss else None})
    return rows


def project(driver: float, maps, nodes: int, cores: int, task_overhead_s: float, as_run: bool = False) -> float:
    """The stage's projected wall time: the driver part, then each map's units longest first
    onto the slots, plus Ray's cost per task (``task_overhead_s`` each, paid by the driver in
    turn). ``as_run``: ``cores`` are the measured machine's, and a local executor's maps run as
    many units at a time as it had workers."""
    total = driver
    for _, c, ts, workers in maps:
        if c > cores:
            what = "the measured run's cores (--measured-cores)" if as_run else "--cores-per-node"
            raise SystemExit(f"error: a unit declares num_cpus={c}, more than {what} = {cores}")
        slots = workers if as_run and workers else nodes * (cores // c)
        total += makespan(ts, slots) + task_overhead_s * len(ts)
    return total


def fmt(seconds: float, short: float = 0.0) -> str:
    """``seconds`` for a table: one decimal below ``short`` seconds, then s, min or h; ``-``
    for ``None`` (not measured)."""
    if seconds is None:
        return "-"
    if seconds < short:
        return f"{seconds:.1f} s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a sa-gym reproduce output folder")
    p.add_argument("--measured-cores", type=int, default=None,
                   help="cores of the machine the run was measured on (default: its results.json)")
    p.add_argument("--cores-per-node", type=int, default=16)
    p.add_argument("--nodes", type=int, nargs="+", default=[1, 8, 64])
    p.add_argument("--rl-seeds", type=int, default=None, help="project the RL stage at this many seeds per condition")
    p.add_argument("--assistance-seeds", type=int, default=None, help="project the assistance at this many seeds per cell")
    p.add_argument("--ray-start-s", type=float, default=8.1, help="Ray's start (scripts/bench_executors.py)")
    p.add_argument("--task-overhead-ms", type=float, default=3.5, help="Ray's cost per task (bench_executors.py)")
    p.add_argument("--tune-trial-s", type=float, default=8.3,
                   help="the slot time a Ray Tune trial holds beyond its own work (measured here: 8.0-8.6 s)")
    p.add_argument("--out", type=Path, default=None, help="also write the projection as JSON here")
    a = p.parse_args(argv)
    for flag, value in (("--cores-per-node", a.cores_per_node), ("--measured-cores", a.measured_cores),
                        ("--rl-seeds", a.rl_seeds), ("--assistance-seeds", a.assistance_seeds)):
        if value is not None and value < 1:
            p.error(f"{flag} {value}: must be at least 1")
    if any(n < 1 for n in a.nodes):
        p.error(f"--nodes {' '.join(map(str, a.nodes))}: every node count must be at least 1")
    if a.ray_start_s < 0 or a.task_overhead_ms < 0 or a.tune_trial_s < 0:
        p.error("--ray-start-s, --task-overhead-ms and --tune-trial-s must be >= 0")

    results = read_json(a.run / "results.json") or {}
    measured_cores = a.measured_cores or (results.get("machine") or {}).get("usable_cores")
    if not measured_cores:
        print(f"error: {a.run}/results.json names no usable_cores; pass --measured-cores N", file=sys.stderr)
        return 2
    overhead = a.task_overhead_ms / 1e3
    rows, missing = [], []
    for name in STAGE_ORDER:
        st = stage_maps(a.run, name, rl_seeds=a.rl_seeds, assistance_seeds=a.assistance_seeds,
                        tune_trial_s=a.tune_trial_s)
        if st is None:
            missing.append(name)
            continue
        driver, maps, note, resumed = st
        measured = (read_json(a.run / name / "done.json") or {}).get("duration_s")  # None: not finished
        units = [t for _, _, ts, _ in maps for t in ts]
        if resumed:  # the measured duration is the last attempt's; the units count every attempt's
            note = f"{note + '; ' if note else ''}resumed with {resumed} units of an earlier attempt"
        row = {"stage": name, "measured_s": measured, "driver_s": driver, "units": len(units), "resumed": resumed,
               "unit_seconds": sum(units), "longest_unit_s": max(units, default=0.0), "note": note,
               "cores_per_unit": sorted({c for _, c, _, _ in maps}),
               "model_measured_cores_s": project(driver, maps, 1, measured_cores, 0.0, as_run=True),
               "nodes": {n: project(driver, maps, n, a.cores_per_node, overhead) for n in a.nodes},
               "maps": [{"desc": d, "cores_per_unit": c, "units": len(ts), "unit_seconds": sum(ts),
                         "longest_unit_s": max(ts, default=0.0),
                         "model_measured_cores_s": project(0.0, [(d, c, ts, w)], 1, measured_cores, 0.0, as_run=True),
                         "nodes": {n: project(0.0, [(d, c, ts, w)], n, a.cores_per_node, overhead) for n in a.nodes}}
                        for d, c, ts, w in maps]}
        rows.append(row)
    if not rows:
        print(f"error: {a.run} holds no finished stage with a units.json (run sa-gym reproduce into it)",
              file=sys.stderr)
        return 2

    costs = unit_costs(a.run)
    print("| stage | unit | count | CPUs each | median | range | peak memory of a worker |\n|---|---|---|---|---|---|---|")
    for u in costs:
        rss = f"{u['peak_rss_mb']:.0f} MB" if u["peak_rss_mb"] else "-"
        what = u["desc"] or ("Ray Tune trials" if u["executor"] == "ray tune" else "units")
        print(f"| `{u['stage']}` | {what} (`{u['unit']}`) | {u['count']} | {u['num_cpus']:g} | "
              f"{fmt(u['median_s'], 10)} | {fmt(u['min_s'], 10)} - {fmt(u['max_s'], 10)} | {rss} |")
    print()
    head = (f"| stage | measured ({measured_cores} cores) | model as run | driver | units | "
            f"unit time | longest unit | " + " | ".join(f"{n} x {a.cores_per_node} cores" for n in a.nodes) + " |")
    print(head)
    print("|" + "---|" * (7 + len(a.nodes)))
    for r in rows:
        extra = f" ({r['note']})" if r["note"] else ""
        print(f"| `{r['stage']}`{extra} | {fmt(r['measured_s'])} | {fmt(r['model_measured_cores_s'])} | "
              f"{fmt(r['driver_s'])} | {r['units']} | {fmt(r['unit_seconds'])} | {fmt(r['longest_unit_s'])} | "
              + " | ".join(fmt(r["nodes"][n]) for n in a.nodes) + " |")
    total = {n: a.ray_start_s + sum(r["nodes"][n] for r in rows) for n in a.nodes}
    finished = [r["measured_s"] for r in rows if r["measured_s"] is not None]
    print(f"| **all** | {fmt(sum(finished))}{' (finished stages)' if len(finished) < len(rows) else ''} | "
          f"{fmt(sum(r['model_measured_cores_s'] for r in rows))} | {fmt(sum(r['driver_s'] for r in rows))} | "
          f"{sum(r['units'] for r in rows)} | {fmt(sum(r['unit_seconds'] for r in rows))} | | "
          + " | ".join(fmt(total[n]) for n in a.nodes) + " |")
    if missing:
        print(f"\nNot in this run (no finished stage with units.json): {', '.join(missing)}.")
    print(f"\nModel: stages in turn; each stage's driver part serial, its maps in turn, each map's units "
          f"longest first onto the slots; Ray start {a.ray_start_s} s once, {a.task_overhead_ms} ms per task, "
          f"{a.tune_trial_s} s more per Ray Tune trial. "
          f"The units' durations were measured with {measured_cores} cores shared by the units running side "
          f"by side, so they may be longer than on an idle node.")
    if a.out:
        atomic_write(a.out, json.dumps({"run": str(a.run), "measured_cores": measured_cores,
                                     "cores_per_node": a.cores_per_node, "rl_seeds": a.rl_seeds,
                                     "assistance_seeds": a.assistance_seeds, "ray_start_s": a.ray_start_s,
                                     "task_overhead_ms": a.task_overhead_ms, "stages": rows,
                                     "total_s": total, "missing": missing,
                                     "unit_costs": costs}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
