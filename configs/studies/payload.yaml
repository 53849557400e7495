# Example study: payload against drive size for the paper's arm, and the robots a line needs.
# The law is `path` (straight gripper line, free timing): with the base job's accel_decel law the
# redundant arm's executable cycle depends on where IPOPT leaves the joints (README, known issues).
# The gripper link (joint q6) carries the part: its mass is the payload axis; torque_scale scales
# every drive's effort limit (a smaller or larger drive). Each variant (payload x drive) runs the
# three moves of one part (home -> pick -> place -> home); the line summary gives the cycle per
# part and the robot count for the takt time. Run: cycleopt study configs/studies/payload.yaml
# (18 cases)
name: payload-vs-drive
base: ../paper_6dof.yaml              # the paper move
mode: grid
set:
  transcription.intervals: 20         # a study-sized mesh (the job's default is 50)
  law.type: path
axes:
  - key: robot.joints[5].link.mass    # gripper + part, kg (robot file: 30)
    name: payload_kg
    values: [10.0, 40.0, 70.0]
  - key: limits.torque_scale
    name: drive
    values: [0.6, 1.0]
line:
  takt_time: 1.5                      # s per part
  operations:                         # each a move: overrides of the variant's job
    - name: pick                      # from the base job's start pose to the pick point
      target: [0.35, -0.25, 0.75]
    - name: place                     # pick point -> place point
      set: {start.position: [0.35, -0.25, 0.75], target.position: [0.25, -0.45, 0.60]}
    - name: home                      # place point -> the start pose, in joints
      set: {start.position: [0.25, -0.45, 0.60], target.joints: [0.0, 3.14, 4.71, 0.0, 0.0, 3.14]}
