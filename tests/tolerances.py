"""Named tolerances, one place (STYLE.md)."""

PAPER_FORMULA_ABS = 1e-12      # printed closed forms vs our matrices (SI, |values| ~ 1)
PINOCCHIO_REL = 1e-9           # relative error against Pinocchio (RNEA, CRBA, FK)
LAGRANGE_VS_RNEA_REL = 1e-10   # our two evaluations of the equations of motion
ENERGY_DRIFT_REL = 1e-6        # energy conservation of a tight-tolerance integration
PAPER_ENERGY_REL = 1e-12       # printed energies/torques vs ours, relative to g * sum(m) * reach
ENERGY_FORMS_REL = 1e-12       # T from the energy function vs 1/2 qd^T M qd (both exact)
KINETIC_FD_REL = 1e-8          # T vs 1/2 sum tr(dA H dA^T) with dA by 4th-order differences
PINOCCHIO_FLOOR = 1e-6         # absolute floor (SI units of the quantity) of relative errors
SYMMETRY_REL = 1e-12           # ||M - M^T|| / ||M||
POWER_BALANCE_REL = 1e-7       # dT/dt identities with finite-difference time derivatives
GRAVITY_HOLD_RATIO = 0.8       # max |gravity torque| / effort limit of the paper robot
