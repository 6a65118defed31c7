"""Trial-level progress of many runs: learning loops announce trials, a bar listens.

:func:`~exo_ilc.sim.learning.run_learning` calls :func:`trial_done` after every completed trial.
Nothing listens by default (a call costs one global lookup). :func:`listening` installs a
listener for the duration of a block: :func:`exo_ilc.parallel.runner.run_tasks` installs one
that advances its bar in this process, and on a Dask worker one that sends the counts to the
client as worker events (topic :data:`TOPIC`, at most one every :data:`SEND_INTERVAL` seconds
per task, the rest when the task ends), so a bar over many runs advances per trial.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = [
    "trial_done",
    "listening",
    "report_from_worker",
    "StepCounter",
    "TOPIC",
    "SEND_INTERVAL",
]

#: The Dask event topic that carries ``(task key, trials)`` from the workers.
TOPIC = "exo-ilc-trials"
#: Seconds between two progress events of one task on a worker.
SEND_INTERVAL = 0.5

_listener: Callable[[int], None] | None = None


def trial_done(count: int = 1) -> None:
    """Announce ``count`` completed trials to the listener, if one is installed.

    Parameters
    ----------
    count : int
        Trials completed since the last call.
    """
    if _listener is not None:
        _listener(count)


@contextmanager
def listening(listener: Callable[[int], None]) -> Iterator[None]:
    """Call ``listener(count)`` for every :func:`trial_done` within the block.

    Parameters
    ----------
    listener : callable
        Called with the number of trials just completed.

    Examples
    --------
    >>> seen = []
    >>> with listening(seen.append):
    ...     trial_done()
    ...     trial_done(2)
    >>> trial_done()  # nobody listens any more
    >>> seen
    [1, 2]
    """
    global _listener
    before, _listener = _listener, listener
    try:
        yield
    finally:
        _listener = before


def report_from_worker(key: str, fn: Callable, *args):
    """Run ``fn(*args)`` on a Dask worker, sending its trials as events of :data:`TOPIC`.

    Parameters
    ----------
    key : str
        The task's key (the client counts the trials per task).
    fn : callable
        The task's function.
    *args
        Its arguments.

    Returns
    -------
    object
        What ``fn`` returns.
    """
    from distributed import get_worker

    worker = get_worker()
    pending = [0, time.monotonic()]

    def send(count: int) -> None:
        pending[0] += count
        now = time.monotonic()
        if now - pending[1] >= SEND_INTERVAL:
            worker.log_event(TOPIC, (key, pending[0]))
            pending[:] = [0, now]

    with listening(send):
        return fn(*args)  # what is still pending is counted when the task's result arrives


class StepCounter:
    """Advances a bar by each task's trials as they are announced, and the rest at its end.

    Parameters
    ----------
    bar : tqdm.tqdm
        The bar (its total the sum of ``steps``).
    steps : dict of str to int
        What each task counts for, by key (:attr:`~exo_ilc.parallel.runner.Task.steps`).
    """

    def __init__(self, bar, steps: dict[str, int]):
        self.bar, self.steps = bar, steps
        self.counted = dict.fromkeys(steps, 0)
        self.done: set[str] = set()
        self.lock = threading.Lock()  # Dask's events arrive on the client's thread

    def add(self, key: str, count: int) -> None:
        """``count`` more trials of task ``key`` (never beyond what it states, or once done).

        Parameters
        ----------
        key : str
            The task's key.
        count : int
            Trials completed.
        """
        with self.lock:
            if key not in self.counted or key in self.done:
                return
            step = max(0, min(int(count), self.steps[key] - 1 - self.counted[key]))
            self.counted[key] += step
            if step:
                self.bar.update(step)

    def listener(self, key: str) -> Callable[[int], None]:
        """What :func:`listening` calls for task ``key``.

        Parameters
        ----------
        key : str
            The task's key.
        """
        return lambda count: self.add(key, count)

    def on_event(self, event) -> None:
        """A worker's ``(key, count)`` event (``Client.subscribe_topic``'s handler).

        Parameters
        ----------
        event : tuple
            ``(timestamp, (key, count))``.
        """
        _, message = event
        try:
            key, count = message
        except (TypeError, ValueError):
            return
        self.add(str(key), count)

    def finish(self, key: str) -> None:
        """Task ``key`` ended: the bar advances by what it had not counted yet.

        Parameters
        ----------
        key : str
            The task's key.
        """
        with self.lock:
            if key in self.done:
                return
            self.done.add(key)
            self.bar.update(self.steps[key] - self.counted[key])
