"""The compiled package's disk cache: every cached entry point is keyed on all its sources."""

from __future__ import annotations

import importlib
import inspect

import numba

from exo_ilc.dynamics.compiled import cache


def test_every_cached_kernel_closes_over_the_source_stamp():
    """numba does not see changes to other files a kernel inlines: the stamp makes it."""
    found = []
    for name in ("packing", "generic", "serial3r", "trial", "threads"):
        module = importlib.import_module(f"exo_ilc.dynamics.compiled.{name}")
        for obj in vars(module).values():
            if (
                not isinstance(obj, numba.core.registry.CPUDispatcher)
                or inspect.getmodule(obj.py_func) is not module
            ):
                continue
            if obj.targetoptions.get("inline", "never") == "always" or not obj._cache:
                continue
            if type(obj._cache).__name__ == "NullCache":
                continue
            cells = obj.py_func.__closure__ or ()
            assert [c.cell_contents for c in cells] == [cache.STAMP], obj.py_func.__qualname__
            found.append(obj.py_func.__name__)
    assert {"trials_fast", "trials_generic", "terms_range", "stage"} <= set(found)


def test_the_stamp_follows_the_sources():
    assert cache.source_stamp() == cache.STAMP
    assert cache.source_stamp(("generic.py",)) != cache.source_stamp(("trial.py",))
