"""The task runner's former home: :mod:`exo_ilc.parallel.runner` (names re-exported here)."""

from exo_ilc.parallel.runner import (
    PROBE_TIMEOUT,
    RunOutcome,
    Task,
    TaskFailure,
    TaskStore,
    check_scheduler_address,
    local_cluster,
    probe_scheduler,
    run_tasks,
)

__all__ = [
    "Task",
    "TaskFailure",
    "RunOutcome",
    "TaskStore",
    "run_tasks",
    "local_cluster",
    "check_scheduler_address",
    "probe_scheduler",
    "PROBE_TIMEOUT",
]
