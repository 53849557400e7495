# Example study: cycle time of the paper move over a 10 x 10 grid of targets in the plane
# z = 0.75 m (x 0.15..0.60 m, y -0.50..-0.05 m, 5 cm spacing): 100 cases, a heat map in
# plots/cycle_time_heatmap.png. benchmarks/study.py times this study.
# Run: cycleopt study configs/studies/workspace.yaml
name: paper-workspace
base: ../paper_6dof.yaml              # the paper move (accel_decel law)
set:
  transcription.intervals: 20
  # converge the OCP to 1e-10 (the default is 1e-8): at 1e-8 the joints the straight line leaves
  # free are not converged, and the table's cycle time depends on where IPOPT stops (two cold
  # runs at 1e-8 and 1e-10 agree in 50 of these 100 cases); at 1e-10 the study warm-starts each
  # case from its nearest finished neighbour (warm_start: auto) and gives what
  # `cycleopt solve` gives for the case (96 of 100; results/bench/study.md)
  solver.tol: 1.0e-10
axes:
  - key: target.position
    workspace:
      plane:
        origin: [0.15, -0.50, 0.75]   # a corner of the rectangle
        u: [0.45, 0.0, 0.0]           # its two edges (m)
        v: [0.0, 0.45, 0.0]
      spacing: 0.05                   # m between points along u and v
