"""Named tolerances, one place (STYLE.md)."""

PAPER_FORMULA_ABS = 1e-12      # printed closed forms vs our matrices (SI, |values| ~ 1)
PINOCCHIO_REL = 1e-9           # relative error against Pinocchio (RNEA, CRBA, FK)
LAGRANGE_VS_RNEA_REL = 1e-10   # our two evaluations of the equations of motion
ENERGY_DRIFT_REL = 1e-6        # energy conservation of a tight-tolerance integration
