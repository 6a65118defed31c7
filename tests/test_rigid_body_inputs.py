"""exo_ilc.dynamics.rigid_body: bad input names the function and the argument."""

import numpy as np
import pytest

from tests.support.robots import ARM_URDF


def test_pinocchio_functions_name_the_function_and_the_argument():
    """mass_matrix on a batch names itself and the shape it takes; computed_torque with NaN
    in u names u."""
    from exo_ilc.dynamics.rigid_body import ArmModel, computed_torque, mass_matrix
    from exo_ilc.errors import ExoIlcInputError

    arm = ArmModel.load(ARM_URDF)
    data = arm.workspace()
    with pytest.raises(ExoIlcInputError, match=r"mass_matrix: q must be one state of shape \(3,\)"):
        mass_matrix(arm, data, np.zeros((5, 3)))
    with pytest.raises(ExoIlcInputError, match=r"^u contains NaN"):
        computed_torque(arm, data, np.zeros(3), np.zeros(3), [np.nan, 0.0, 0.0])
