"""Where independent tasks run: in this process, or on a Dask distributed cluster.

:func:`run_tasks` takes a list of :class:`Task` (a picklable function and its arguments) and
runs them

* serially in this process (``workers=1`` and no scheduler);
* on an in-process ``distributed.LocalCluster`` sized to the machine by default:
  ``n_workers`` = the number of cores (or ``workers``), one thread each, separate processes,
  bound to 127.0.0.1, no dashboard unless ``dashboard=True``;
* on an existing cluster, ``scheduler="tcp://HOST:PORT"`` (started e.g. with
  ``dask scheduler --host 127.0.0.1 --port 8786`` and ``dask worker tcp://127.0.0.1:8786``,
  or by dask-jobqueue on Slurm/PBS). The address is checked first (:func:`probe_scheduler`):
  a closed port, a host that does not answer, or a server that is not a Dask scheduler (an
  HTTP server, say, which Dask's own connection would wait for without end) is an
  :class:`~exo_ilc.errors.ExoIlcInputError` within ``connect_timeout`` seconds.

Tasks are submitted with ``Client.submit`` and collected with ``as_completed``: every result
is handed to ``on_result`` (e.g. stored in a :class:`TaskStore`) as soon as it arrives, so an
interrupted run loses only the tasks in flight and a resumed one skips what is stored. A task
that raises is reported (its label names e.g. the patient and the law) and the others go on.
A task that says how many trials it runs (:attr:`Task.trials`) advances the progress bar per
trial, wherever it runs (:mod:`exo_ilc.parallel.progress`).
A worker that dies has its tasks rerun on another worker by Dask (``distributed.scheduler.
allowed-failures``, default 3). Ctrl-C or SIGTERM (:mod:`exo_ilc.interrupt`) cancels the
outstanding futures, closes the client and the local cluster (no worker process is left
behind) and returns what had arrived, with :attr:`RunOutcome.interrupted` set.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import logging
import os
import re
import signal
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from exo_ilc.errors import ExoIlcInputError
from exo_ilc.interrupt import interruptible, received
from exo_ilc.io import atomic_write_bytes
from exo_ilc.parallel.progress import TOPIC, StepCounter, listening, report_from_worker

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

_KEY = re.compile(r"^[A-Za-z0-9_.=-]+$")
_ADDRESS = re.compile(r"^(tcp|tls|ucx)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")
#: Seconds :func:`probe_scheduler` waits by default for a scheduler's answer.
PROBE_TIMEOUT = 5.0


@dataclass(frozen=True)
class Task:
    """One unit of work.

    Attributes
    ----------
    key : str
        Unique among the tasks of a run; letters, digits and ``_ . = -`` (it names the stored
        result file).
    fn : callable
        A module-level function (pickled by reference to the workers).
    args : tuple
        Its positional arguments (picklable plain data).
    label : str
        What a person reads in a failure report, e.g. ``"patient 3, law pd_type"``.
    trials : int
        The trials it runs at most (its learning loops' iterations): the progress bar counts
        them one by one. 0: the task counts as one step.
    """

    key: str
    fn: Callable
    args: tuple = ()
    label: str = ""
    trials: int = 0

    @property
    def steps(self) -> int:
        """What the task counts for on a progress bar: its trials, or 1."""
        return max(int(self.trials), 1)

    def __post_init__(self):
        if not _KEY.match(self.key):
            raise ValueError(f"task key {self.key!r} has characters other than [A-Za-z0-9_.=-]")


@dataclass(frozen=True)
class TaskFailure:
    """A task that raised.

    Attributes
    ----------
    key, label : str
    error : str
        ``ExceptionType: message``.
    traceback : str
    exception : BaseException or None
        The exception itself (re-raised by callers that stop on the first error).
    """

    key: str
    label: str
    error: str
    traceback: str = ""
    exception: BaseException | None = None


@dataclass
class RunOutcome:
    """What :func:`run_tasks` did.

    Attributes
    ----------
    results : dict of str to object
        Results of the tasks computed in this run, by key.
    failures : list of TaskFailure
    computed : int
        Tasks that finished (successfully or not) in this run.
    where : str
        ``"serial"``, ``"LocalCluster(n)"`` or the scheduler address.
    seconds : float
        Wall time of the run (cluster start-up included).
    interrupted : bool
        Whether SIGINT / SIGTERM (or ``stop_when``) stopped the run before every task was
        done; the results are those that had arrived.
    """

    results: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)
    computed: int = 0
    where: str = "serial"
    seconds: float = 0.0
    interrupted: bool = False

    def raise_first_failure(self) -> None:
        """Raise the first failed task's exception (unless the run was interrupted).

        For the commands whose every task must succeed (``compare``, ``study``); a cohort
        reports its failures instead.
        """
        if self.failures and not self.interrupted:
            first = self.failures[0]
            if first.exception is not None:
                raise first.exception
            raise RuntimeError(f"{first.label}: {first.error}")


class TaskStore:
    """Results stored one JSON file per task in a folder, written atomically.

    Parameters
    ----------
    folder : path-like
        Created if needed. A file appears only once its result is complete (temporary file,
        rename), so what is there after an interrupted or killed run is valid.
    durable : bool
        Also fsync every file and the folder (default off: an fsync costs milliseconds per
        task, and what a power failure could still truncate :meth:`valid_keys` discards, to
        be recomputed).
    """

    suffix = ".json"

    def __init__(self, folder, durable: bool = False):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.durable = durable

    def path(self, key: str) -> Path:
        """File of task ``key``.

        Parameters
        ----------
        key : str
            Task key.
        """
        return self.folder / f"{key}{self.suffix}"

    def keys(self) -> set[str]:
        """Keys of the stored results."""
        return {p.name[: -len(self.suffix)] for p in self.folder.glob(f"*{self.suffix}")}

    def put(self, key: str, value) -> None:
        """Store a JSON-serializable result.

        Parameters
        ----------
        key : str
            Task key.
        value : object
            JSON-serializable result.
        """
        text = json.dumps(value, allow_nan=True, sort_keys=True) + "\n"
        atomic_write_bytes(self.path(key), text.encode(), durable=self.durable)

    def valid_keys(self) -> set[str]:
        """Keys whose file holds a whole JSON document; other files are removed."""
        good = set()
        for key in self.keys():
            try:
                self.get(key)
            except (OSError, ValueError):
                self.path(key).unlink(missing_ok=True)
            else:
                good.add(key)
        return good

    def get(self, key: str):
        """The stored result of task ``key``.

        Parameters
        ----------
        key : str
            Task key.
        """
        return json.loads(self.path(key).read_text())

    def clear(self) -> int:
        """Remove every stored result; returns how many there were."""
        paths = list(self.folder.glob(f"*{self.suffix}"))
        for p in paths:
            p.unlink()
        return len(paths)


def local_cluster(workers: int | None = None, dashboard: bool = False):
    """The embedded default cluster: ``distributed.LocalCluster`` on 127.0.0.1.

    Parameters
    ----------
    workers : int, optional
        Worker processes (default: the number of cores), one thread each.
    dashboard : bool
        Serve Dask's dashboard on a free 127.0.0.1 port (default: none).

    Returns
    -------
    distributed.LocalCluster
    """
    from distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    # The worker processes are started with SIGINT ignored (they inherit it): a Ctrl-C in the
    # terminal then reaches only this process, which cancels the work and closes the cluster,
    # instead of every worker printing a KeyboardInterrupt traceback.
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        return LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0" if dashboard else None,
            # the scheduler's HTTP routes (health, and the dashboard if asked) on a free
            # 127.0.0.1 port, never Dask's default 8787
            scheduler_kwargs={"dashboard": dashboard, "dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
        )
    finally:
        if main:
            signal.signal(signal.SIGINT, old)


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def check_scheduler_address(address: str) -> str:
    """``address`` if it is a Dask scheduler address ``PROTOCOL://HOST:PORT``.

    Parameters
    ----------
    address : str
        E.g. ``tcp://127.0.0.1:8786`` (``tcp``, ``tls`` or ``ucx``; port 1 to 65535), or an
        ``inproc://`` address of this process.

    Returns
    -------
    str

    Raises
    ------
    ExoIlcInputError
        Anything else, named in one line.

    Examples
    --------
    >>> check_scheduler_address("tcp://127.0.0.1:8786")
    'tcp://127.0.0.1:8786'
    """
    m = _ADDRESS.match(address) if isinstance(address, str) else None
    inproc = isinstance(address, str) and re.match(r"^inproc://\S+$", address)
    if not inproc and (m is None or not 1 <= int(m.group(3)) <= 65535):
        raise ExoIlcInputError(
            f"scheduler address {address!r}: expected one like tcp://127.0.0.1:8786 "
            "(port 1 to 65535)"
        )
    return address


async def _identity(address: str, timeout: float) -> dict:
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)  # Dask's handshake: may never return
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def probe_scheduler(address: str, timeout: float = PROBE_TIMEOUT) -> None:
    """Make sure a Dask scheduler answers at ``address`` within ``timeout`` seconds.

    Dask's own connection waits without end for a server that accepts the connection but
    never speaks Dask (an HTTP server, say); this probe gives up after ``timeout``.

    Parameters
    ----------
    address : str
        The scheduler's address (checked by :func:`check_scheduler_address`).
    timeout : float
        Seconds for the whole exchange (connection, handshake, answer).

    Raises
    ------
    ExoIlcInputError
        One line: the address is malformed, nothing answers there (closed port, unknown or
        silent host), or what answers is not a Dask scheduler.
    """
    check_scheduler_address(address)
    if address.startswith("inproc://"):
        return

    def ask():
        return asyncio.run(asyncio.wait_for(_identity(address, timeout), timeout))

    # in a thread of its own, so that a caller already running an event loop (a notebook)
    # can probe too
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        try:
            reply = pool.submit(ask).result()
        except TimeoutError:
            raise ExoIlcInputError(
                f"--scheduler {address}: no Dask scheduler answered within {timeout:g} s"
            ) from None
        except Exception as exc:  # refused, unknown host, garbage from a foreign server
            raise ExoIlcInputError(
                f"--scheduler {address}: cannot reach a Dask scheduler ({_describe(exc)})"
            ) from None
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise ExoIlcInputError(f"--scheduler {address}: the server there is not a Dask scheduler")


def _validate(tasks: list[Task], workers, scheduler) -> None:
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        dup = next(k for i, k in enumerate(keys) if k in keys[:i])
        raise ValueError(f"task keys must be unique ({dup!r} is given twice)")
    if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
        raise ExoIlcInputError(f"--workers must be a positive integer, got {workers!r}")
    if scheduler is not None:
        check_scheduler_address(scheduler)


def run_tasks(
    tasks: Iterable[Task],
    workers: int | None = None,
    scheduler: str | None = None,
    on_result: Callable[[Task, object], None] | None = None,
    progress: bool | str = False,
    dashboard: bool = False,
    keep_results: bool = True,
    connect_timeout: float = 30.0,
    serial: bool | None = None,
    stop_when: Callable[[object], bool] | None = None,
) -> RunOutcome:
    """Run independent tasks serially or on Dask, streaming results as they finish.

    Parameters
    ----------
    tasks : iterable of Task
    workers : int, optional
        1: serially in this process; otherwise the size of the local cluster (default: all
        cores). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``).
    on_result : callable, optional
        ``on_result(task, result)`` in this process as each result arrives (store it there).
    progress : bool or str
        A tqdm bar (a string is its label) counting finished tasks, or the trials of the
        tasks that state them (:attr:`Task.trials`), trial by trial as they run.
    dashboard : bool
        Serve the local cluster's dashboard (on 127.0.0.1).
    keep_results : bool
        Keep the results in :attr:`RunOutcome.results` (turn off for large runs that store
        them through ``on_result``).
    connect_timeout : float
        Seconds to wait for the scheduler's answer (see :func:`probe_scheduler`).
    serial : bool, optional
        Default: serial exactly when ``workers == 1`` and there is no scheduler; False runs
        on a cluster even then (a 1-worker ``LocalCluster``), True serially regardless.
    stop_when : callable, optional
        ``stop_when(result)`` true stops the run after that result as an interruption does
        (e.g. a result that says it was cut short by a signal).

    Returns
    -------
    RunOutcome

    Raises
    ------
    ExoIlcInputError
        Bad ``workers`` or ``scheduler``, or a scheduler that does not answer within
        ``connect_timeout``.
    """
    tasks = list(tasks)
    _validate(tasks, workers, scheduler)
    outcome = RunOutcome()
    start = time.perf_counter()
    label = progress if isinstance(progress, str) else "tasks"
    per_trial = any(t.trials for t in tasks)
    bar = tqdm(
        total=sum(t.steps for t in tasks),
        desc=label,
        unit="trial" if per_trial else "task",
        disable=not progress,
        mininterval=0.5,
    )
    counter = StepCounter(bar, {t.key: t.steps for t in tasks})

    def finish(task: Task, result=None, exc: BaseException | None = None, tb: str = ""):
        """Record one finished task; True when the run must stop."""
        outcome.computed += 1
        if exc is not None:
            outcome.failures.append(TaskFailure(task.key, task.label, _describe(exc), tb, exc))
        else:
            if on_result is not None:
                on_result(task, result)
            if keep_results:
                outcome.results[task.key] = result
        counter.finish(task.key)
        asked = exc is None and stop_when is not None and stop_when(result)
        stop = received() is not None or asked
        outcome.interrupted = outcome.interrupted or stop
        return stop

    try:
        with interruptible():  # SIGINT and SIGTERM raise Interrupted (a KeyboardInterrupt)
            if not tasks:
                pass
            elif serial or (serial is None and scheduler is None and workers == 1):
                outcome.where = "serial"
                _run_serial(tasks, finish, counter)
            else:
                _run_dask(
                    tasks, workers, scheduler, dashboard, connect_timeout, finish, outcome, counter
                )
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: keep what arrived
        outcome.interrupted = True
    finally:
        bar.close()
        outcome.seconds = time.perf_counter() - start
    return outcome


def _run_serial(tasks: list[Task], finish, counter: StepCounter) -> None:
    """Run the tasks one after another in this process until ``finish`` says stop.

    A task that raises is reported through ``finish`` and the others go on.
    """
    for task in tasks:
        try:
            with listening(counter.listener(task.key)):
                result = task.fn(*task.args)
        except Exception as exc:  # reported, the others go on
            stop = finish(task, exc=exc, tb=traceback.format_exc())
        else:
            stop = finish(task, result)
        if stop:
            break


def _run_dask(
    tasks, workers, scheduler, dashboard, connect_timeout, finish, outcome, counter
) -> None:
    from distributed import Client, as_completed

    cluster = None
    client = None
    futures = []
    try:
        if scheduler is None:
            cluster = local_cluster(workers, dashboard)
            client = Client(cluster, set_as_default=False)
            outcome.where = f"LocalCluster({len(cluster.workers)})"
        else:
            probe_scheduler(scheduler, connect_timeout)
            try:
                client = Client(scheduler, timeout=connect_timeout, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise ExoIlcInputError(
                    f"--scheduler {scheduler}: cannot reach it ({_describe(exc)})"
                ) from None
            outcome.where = scheduler
        token = uuid.uuid4().hex[:12]  # keys unique on a shared cluster
        by_key = {}
        if any(t.trials for t in tasks):
            client.subscribe_topic(TOPIC, counter.on_event)
        for task in tasks:
            call = (report_from_worker, task.key, task.fn) if task.trials else (task.fn,)
            fut = client.submit(*call, *task.args, key=f"{task.key}-{token}", pure=False)
            by_key[fut.key] = task
            futures.append(fut)
        for fut in as_completed(futures, loop=client.loop):
            task = by_key[fut.key]
            if fut.status == "error":
                exc = fut.exception()
                tb = "".join(traceback.format_tb(fut.traceback())) if fut.traceback() else ""
                finish(task, exc=exc, tb=tb)
            elif fut.status == "cancelled":
                finish(task, exc=RuntimeError("cancelled by the cluster"))
            elif finish(task, fut.result()):
                raise KeyboardInterrupt("stopped")  # cancels the rest, below
            fut.release()
    except BaseException:
        if client is not None and futures:
            try:
                client.cancel(futures, force=True)
            except Exception:  # pragma: no cover - best effort while shutting down
                pass
        raise
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
