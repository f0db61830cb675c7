"""Ray against the local executor on this machine: the quick guidance and assistance studies'
units, and Ray's per-task scheduling overhead.

Measured in one run, on the same cores (``--cpus``, default 2):

* **Ray start**: ``ray.init(num_cpus=N)`` of a local instance (paid once per run).
* **Per-task overhead**: many empty tasks submitted at once (``--empty-tasks``): wall time per
  task (the scheduling throughput), and one task at a time submitted and awaited (the round
  trip of a single unit).
* **Studies**: the quick guidance study's novice x condition units (the flash cards learned
  once, then ``run_conditions``) and the quick assistance evaluation's cells (the recogniser
  fitted once, then ``evaluate_assistance``), each with ``LocalExecutor(n_jobs=N)`` (joblib
  processes) and ``RayExecutor`` on the same N cores, alternated ``--repeats`` times; the
  overhead is the median Ray / local wall-time ratio minus one (target <= 10 %). The results
  of both are checked to be identical.
* **Per unit**: each unit's duration and the peak resident memory of the worker that ran it.

    nice -n 10 python scripts/bench_executors.py [--cpus 2] [--repeats 2] [--empty-tasks 1000] [--out bench.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

from sa_gym._io import atomic_write, dumps_json  # noqa: E402
from sa_gym.executors import LocalExecutor, RayExecutor  # noqa: E402


def empty(unit):
    return unit


def measured(unit, fn, **shared):
    """``fn(unit, **shared)`` with its duration and the worker's peak resident memory."""
    t0 = time.perf_counter()
    out = fn(unit, **shared)
    return {"result": out, "seconds": time.perf_counter() - t0,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def strip_timing(o):
    if isinstance(o, dict):
        return {k: strip_timing(v) for k, v in o.items() if k not in ("seconds", "fit_seconds", "elapsed_s")}
    if isinstance(o, list):
        return [strip_timing(v) for v in o]
    return o


def per_unit(rows):
    secs = [r["seconds"] for r in rows]
    return {"n": len(rows), "median_s": statistics.median(secs), "min_s": min(secs), "max_s": max(secs),
            "sum_s": sum(secs), "peak_rss_mb": max(r["peak_rss_mb"] for r in rows)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cpus", type=int, default=2, help="cores for both executors (default 2)")
    p.add_argument("--repeats", type=int, default=2, help="alternations local / ray per study (default 2)")
    p.add_argument("--empty-tasks", type=int, default=1000, help="empty tasks for the overhead (default 1000)")
    p.add_argument("--out", default=None, help="write the figures as JSON here")
    a = p.parse_args(argv)

    import ray

    from sa_gym.evaluation import assistance as ae
    from sa_gym.evaluation import guidance as gd

    out: dict = {"cpus": a.cpus, "repeats": a.repeats}
    t0 = time.perf_counter()
    ex = RayExecutor(num_cpus=a.cpus)
    ex.start()
    out["ray_start_s"] = time.perf_counter() - t0
    local = LocalExecutor(n_jobs=a.cpus)
    try:
        # ---------------------------------------------------------------- per-task overhead
        ex.map(empty, range(4 * a.cpus))  # workers up
        t0 = time.perf_counter()
        assert ex.map(empty, range(a.empty_tasks)) == list(range(a.empty_tasks))
        batch = time.perf_counter() - t0
        task = ray.remote(empty)
        t0 = time.perf_counter()
        for i in range(100):
            ray.get(task.remote(i))
        rtt = (time.perf_counter() - t0) / 100
        out["empty_tasks"] = {"n": a.empty_tasks, "wall_s": batch, "ms_per_task": 1e3 * batch / a.empty_tasks,
                              "round_trip_ms": 1e3 * rtt}
        print(f"Ray start {out['ray_start_s']:.1f} s; {a.empty_tasks} empty tasks in {batch:.2f} s: "
              f"{1e3 * batch / a.empty_tasks:.2f} ms per task; one task submitted and awaited: {1e3 * rtt:.1f} ms")

        # ---------------------------------------------------------------- guidance (quick)
        cfg = gd.GuidanceConfig.preset("quick")
        structures = gd.learn_guidance_structure(cfg, progress=False)
        times = {"local": [], "ray": []}
        res = {}
        for _ in range(a.repeats):
            for name, executor in (("local", local), ("ray", ex)):
                t0 = time.perf_counter()
                res[name] = gd.run_conditions(cfg, structures, progress=False, executor=executor)
                times[name].append(time.perf_counter() - t0)
        assert json.dumps(res["local"]) == json.dumps(res["ray"]), "guidance: local and ray differ"
        conds = structures.conditions(cfg.oracle)
        units = [(e, o, c) for e, o in gd.novice_seeds(cfg.seed, cfg.n_novices) for c in conds]
        rows = ex.map(measured, units, shared={"fn": gd._novice_unit, "run_kw": cfg.run_kwargs(), "structures": {
            c: structures.structure_of(c) for c in conds}})
        out["guidance_quick"] = {"units": len(units), "local_s": times["local"], "ray_s": times["ray"],
                                 "overhead": statistics.median(times["ray"]) / statistics.median(times["local"]) - 1,
                                 "identical": True, "per_unit": per_unit(rows)}
        g = out["guidance_quick"]
        print(f"guidance quick, {len(units)} novice x condition units: local {statistics.median(g['local_s']):.1f} s, "
              f"ray {statistics.median(g['ray_s']):.1f} s (overhead {100 * g['overhead']:+.1f} %); per unit median "
              f"{g['per_unit']['median_s']:.2f} s, peak RSS {g['per_unit']['peak_rss_mb']:.0f} MB; identical results")

        # ---------------------------------------------------------------- assistance (quick)
        acfg = ae.AssistEvalConfig.preset("quick", n_jobs=a.cpus, bench_steps=0)
        recognizer, _, _ = ae.fit_assistance_models(acfg)
        times = {"local": [], "ray": []}
        res = {}
        for _ in range(a.repeats):
            for name, executor in (("local", None), ("ray", ex)):  # local: today's joblib cells
                t0 = time.perf_counter()
                res[name] = ae.evaluate_assistance(acfg, recognizer=recognizer, progress=False, executor=executor)
                times[name].append(time.perf_counter() - t0)
        assert json.dumps(strip_timing(res["local"])) == json.dumps(strip_timing(res["ray"])), "assistance differs"
        cells = [(op, float(lat), pol) for op in acfg.operators for lat in acfg.latencies for pol in acfg.policies]
        rows = ex.map(measured, cells, shared={"fn": ae._cell_unit, "recognizer": recognizer, "config": acfg})
        out["assistance_quick"] = {"units": len(cells), "local_s": times["local"], "ray_s": times["ray"],
                                   "overhead": statistics.median(times["ray"]) / statistics.median(times["local"]) - 1,
                                   "identical": True, "per_unit": per_unit(rows),
                                   "episodes_per_cell": sum(len(t) for t in acfg.tasks.values()) * acfg.n_seeds,
                                   "per_cell_s": {f"{c[0]}/{c[1]}/{c[2]}": r["seconds"] for c, r in zip(cells, rows)}}
        s = out["assistance_quick"]
        print(f"assistance quick, {len(cells)} cells: local {statistics.median(s['local_s']):.1f} s, "
              f"ray {statistics.median(s['ray_s']):.1f} s (overhead {100 * s['overhead']:+.1f} %); per cell median "
              f"{s['per_unit']['median_s']:.1f} s (max {s['per_unit']['max_s']:.1f} s), peak RSS "
              f"{s['per_unit']['peak_rss_mb']:.0f} MB; identical results")
        total_local = statistics.median(g["local_s"]) + statistics.median(s["local_s"])
        total_ray = statistics.median(g["ray_s"]) + statistics.median(s["ray_s"])
        out["overall_overhead"] = total_ray / total_local - 1
        out["overall_overhead_with_start"] = (total_ray + out["ray_start_s"]) / total_local - 1
        print(f"both studies: ray / local - 1 = {100 * out['overall_overhead']:+.1f} % "
              f"({100 * out['overall_overhead_with_start']:+.1f} % with the Ray start); target <= +10 %")
    finally:
        ex.close()
    if a.out:
        atomic_write(a.out, dumps_json(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
