# Example study: cycle time of the paper move over a 10 x 10 grid of targets in the plane
# z = 0.75 m (x 0.15..0.60 m, y -0.50..-0.05 m, 5 cm spacing): 100 cases, a heat map in
# plots/cycle_time_heatmap.png. benchmarks/study.py times this study.
# Run: cycleopt study configs/studies/workspace.yaml
name: paper-workspace
base: ../paper_6dof.yaml              # the paper move (accel_decel law)
set:
  transcription.intervals: 20
axes:
  - key: target.position
    workspace:
      plane:
        origin: [0.15, -0.50, 0.75]   # a corner of the rectangle
        u: [0.45, 0.0, 0.0]           # its two edges (m)
        v: [0.0, 0.45, 0.0]
      spacing: 0.05                   # m between points along u and v
