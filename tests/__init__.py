"""exo-ilc's tests.

One BLAS thread, as in the subprocesses the tests start (``tests/support/sessions.py:env``):
results compared across processes (a session against the same run in this process) must not
depend on how many threads split a BLAS sum. This package is imported before any test module
and before NumPy, so the setting takes effect.
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"
