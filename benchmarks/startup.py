"""Start-up time of ``exo-ilc``, as a ratio to Python importing NumPy and SciPy's linalg.

    PYTHONPATH=src python benchmarks/startup.py [OUT.json [REPEATS]]

Every command line below and the baseline ``python -c "import numpy, scipy.linalg"`` run as
fresh processes, interleaved, ``REPEATS`` times (default 7); each figure is the median wall
time of the command over the median of the baseline in the same run
(``startup_ratio[command]``; goal <= 2). ``--help`` of a command is what every run of it pays
before it does anything: the whole parser is built.  Nothing is asserted.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

BASELINE = [sys.executable, "-c", "import numpy, scipy.linalg"]
CLI = [sys.executable, "-c", "import sys; from exo_ilc.cli import main; sys.exit(main())"]
COMMANDS = {
    "exo-ilc --help": ["--help"],
    "session --help": ["session", "--help"],
    "session add --help": ["session", "add", "--help"],
    "session status --help": ["session", "status", "--help"],
    "session serve --help": ["session", "serve", "--help"],
    "cohort --help": ["cohort", "--help"],
    "compare --help": ["compare", "--help"],
    "play --help": ["play", "--help"],
}


def _wall(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _median(x: list[float]) -> float:
    s = sorted(x)
    return s[len(s) // 2] if len(s) % 2 else 0.5 * (s[len(s) // 2 - 1] + s[len(s) // 2])


def measure(repeats: int = 7, commands: dict | None = None) -> dict:
    """Median wall times and their ratios to the NumPy + SciPy import baseline.

    Parameters
    ----------
    repeats : int
        Runs of each command line (and of the baseline, between them).
    commands : dict of str to list of str, optional
        Name to ``exo-ilc`` arguments (default :data:`COMMANDS`).

    Returns
    -------
    dict
        ``startup_baseline_s``, ``startup_s`` and ``startup_ratio`` (per command),
        ``startup_ratio_max``, ``repeats``, ``load_average``.
    """
    commands = COMMANDS if commands is None else commands
    _wall(BASELINE)  # the page cache warm for both
    _wall(CLI + ["--help"])
    base, times = [], {name: [] for name in commands}
    load = os.getloadavg()
    for _ in range(repeats):
        for name, args in commands.items():
            base.append(_wall(BASELINE))
            times[name].append(_wall(CLI + args))
    b = _median(base)
    ratio = {name: _median(t) / b for name, t in times.items()}
    return {
        "startup_baseline_s": b,
        "startup_s": {name: _median(t) for name, t in times.items()},
        "startup_ratio": ratio,
        "startup_ratio_max": max(ratio.values()),
        "startup_goal_ratio": 2.0,
        "repeats": repeats,
        "load_average": load,
    }


if __name__ == "__main__":
    args = sys.argv[1:]
    result = measure(int(args[1]) if len(args) > 1 else 7)
    text = json.dumps(result, indent=1) + "\n"
    if args:
        Path(args[0]).write_text(text)
    print(text, end="")
