"""Exceptions raised by exo-ilc.

Every error a user can cause by feeding in something wrong derives from
:class:`ExoIlcInputError`, so that the command-line interface can print it as one
line and exit with code 2.
"""


class ExoIlcInputError(ValueError):
    """Bad input: a file, key, joint, shape or value that the toolkit cannot accept."""


class UnsupportedChainError(ExoIlcInputError):
    """A kinematic structure that a model cannot represent (branch, floating base, ...)."""


class SimulationDiverged(RuntimeError):
    """A trial's state turned non-finite or left its stated bound.

    Attributes
    ----------
    iteration : int
        The iteration (1-based) whose trial stopped.
    sample : int
        The sample index at which the state left its bound.
    """

    def __init__(self, message: str, iteration: int = 0, sample: int = 0):
        super().__init__(message)
        self.iteration = iteration
        self.sample = sample


class UpdateRefused(RuntimeError):
    """A learning law declines one update (a non-finite intermediate, a model it cannot build).

    The trial that caused it is kept out of what the law learned; the caller proposes a
    finite fallback and says why in one line.
    """
