"""Cohort throughput on a local Dask cluster, Dask's per-task overhead, and a projection.

Called by ``benchmarks/run.py`` (keys ``cohort_*`` of its JSON); on its own:

    python benchmarks/cohort_bench.py [--quick]

* ``cohort_trials_per_s_1w`` / ``_2w`` -- patient-trials per second of ``run_cohort`` on a
  ``LocalCluster`` of 1 and 2 workers (see below),
  counted from submission to the last stored result (cluster start-up excluded; it is
  ``cohort_cluster_start_s``);
* ``dask_task_overhead_ms`` -- wall time per trivial task through :func:`run_tasks` on the
  2-worker cluster (submit, schedule, run, return, as_completed), and
  ``dask_task_overhead_stored_ms`` the same with each result stored as a JSON file (the
  cohort's per-task store, fsync included);
* ``cohort_trial_s`` and ``cohort_task_setup_s`` -- one trial plus its law update, and the
  rest of a task (building the arms, the law, the mismatch figures), from the 1-worker run;
* ``cohort_projection_s`` -- a 10,000-patient x 11-law cohort of 30 trials on 100 workers:
  ``tasks x (set-up + 30 x trial) / 100`` for the compute, bounded below by
  ``tasks x per-task overhead`` for one client handing out tasks and storing results.

The cohort runs are 2 patients x every registered law x 5 trials of the paper's 5 s
reference at 1 ms (``--quick``: 2 patients x ``pd_type`` x 2 trials of 0.2 s).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from exo_ilc.config.scenario import load_scenario
from exo_ilc.control.registry import LAWS
from exo_ilc.parallel.runner import Task, TaskStore, local_cluster, run_tasks
from exo_ilc.studies.cohort import run_cohort

PROJECTION = {"patients": 10_000, "laws": 11, "iterations": 30, "workers": 100}


def _trivial(i: int) -> int:
    return i


def _overhead(address: str, n: int, store: TaskStore | None) -> float:
    tasks = [Task(f"t{i}", _trivial, (i,)) for i in range(n)]
    on_result = (lambda t, r: store.put(t.key, {"r": r})) if store is not None else None
    run_tasks(tasks[:4], scheduler=address)  # warm the connection and the workers
    start = time.perf_counter()
    run_tasks(tasks, scheduler=address, on_result=on_result, keep_results=False)
    return (time.perf_counter() - start) / n


def bench_cohort(quick: bool = False) -> dict:
    """Measure the cohort figures (see the module docstring); returns a dict for the JSON."""
    config = load_scenario().config
    if quick:
        config["run"]["duration"] = 0.2
    patients, iterations = (2, 2) if quick else (2, 5)
    laws = ("pd_type",) if quick else LAWS  # the projection is for every registered law
    sizes = (1,) if quick else (1, 2)
    out: dict = {"iterations": iterations, "patients": patients, "laws": list(laws)}
    engine = config.get("nonlinear", {}).get("engine", "pinocchio")
    out["engine"] = engine
    with tempfile.TemporaryDirectory(prefix="exo_ilc_bench_") as tmp:
        for n in sizes:
            start = time.perf_counter()
            cluster = local_cluster(n)
            out["cohort_cluster_start_s"] = time.perf_counter() - start
            try:
                address = cluster.scheduler_address
                # warm-up: imports on the workers (and compilation caches) are not throughput
                run_cohort(
                    f"{tmp}/w{n}",
                    n,
                    ("pd_type",),
                    1,
                    99,
                    scheduler=address,
                    progress=False,
                    config=config,
                )
                start = time.perf_counter()
                res = run_cohort(
                    f"{tmp}/c{n}",
                    patients,
                    laws,
                    iterations,
                    0,
                    scheduler=address,
                    progress=False,
                    config=config,
                )
                wall = time.perf_counter() - start
                trials = patients * len(laws) * iterations
                out[f"cohort_trials_per_s_{n}w"] = trials / wall
                store = TaskStore(f"{tmp}/c{n}/tasks")
                done = [store.get(k) for k in store.keys()]
                out[f"cohort_task_s_{n}w"] = sum(d["seconds"] for d in done) / len(done)
                if n == 1:  # split a task into set-up and per-trial cost (trial + update)
                    learn = sum(d["learning_seconds"] for d in done)
                    out["cohort_trial_s"] = learn / sum(d["trials"] for d in done)
                    out["cohort_task_setup_s"] = (sum(d["seconds"] for d in done) - learn) / len(
                        done
                    )
                if n == sizes[-1]:
                    m = 20 if quick else 400
                    _overhead(address, m // 4, None)  # warm-up (first submissions are slower)
                    out["dask_task_overhead_ms"] = 1e3 * _overhead(address, m, None)
                    out["dask_task_overhead_stored_ms"] = 1e3 * _overhead(
                        address, m, TaskStore(f"{tmp}/trivial")
                    )
                assert res.complete
            finally:
                cluster.close()
    # Projection: one task = set-up + K x (trial + law update), from the 1-worker run.
    task_s = out["cohort_task_s_1w"]
    p = PROJECTION
    tasks = p["patients"] * p["laws"]
    per_task = out["cohort_task_setup_s"] + p["iterations"] * out["cohort_trial_s"]
    compute = tasks * per_task / p["workers"]
    scheduler_bound = tasks * out["dask_task_overhead_stored_ms"] / 1e3
    out["cohort_projection_s"] = max(compute, scheduler_bound)
    out["cohort_projection"] = {
        **p,
        "tasks": tasks,
        "seconds_per_task": per_task,
        "compute_bound_s": compute,
        "scheduler_bound_s": scheduler_bound,
        "measured_task_s": task_s,
    }
    return out


def print_cohort(r: dict) -> None:
    """Print the cohort figures of :func:`bench_cohort`."""
    rate = ", ".join(f"{r[k]:.2f} ({k[-2:]})" for k in r if k.startswith("cohort_trials_per_s"))
    print(
        f"  cohort ({r['engine']} engine): patient-trials/s {rate}; cluster start "
        f"{r['cohort_cluster_start_s']:.1f} s; Dask per-task overhead "
        f"{r['dask_task_overhead_ms']:.2f} ms ({r['dask_task_overhead_stored_ms']:.2f} ms "
        "with the JSON store)"
    )
    p = r["cohort_projection"]
    print(
        f"  projected {p['patients']} patients x {p['laws']} laws x {p['iterations']} trials "
        f"on {p['workers']} workers: {r['cohort_projection_s'] / 3600:.2f} h "
        f"(compute {p['compute_bound_s']:.0f} s, scheduler {p['scheduler_bound_s']:.0f} s)"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    r = bench_cohort(args.quick)
    print_cohort(r)
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
