"""Where independent tasks run: serially in this process or on a Dask cluster.

* :mod:`exo_ilc.parallel.runner` -- tasks, the task store, serial or Dask runs.
"""

__all__: list[str] = []
