# Hard and edge cases of the minimum-time OCP with closed-form answers (toppra-style suite).
#
# Loaded by tests/problem/test_ocp.py::test_case. Every case has a `remark` (what it proves or which
# bug it came from) and an `expected` mapping; the test asserts every expected field and rejects
# fields it does not know:
#   cycle_time + rel_tol        T [s] and its relative tolerance
#   status                      IPOPT return status
#   peak_velocity (+ peak_velocity_rel)  max |qd| over the nodes and joints [m/s or rad/s]
#   final_tool_speed (+ final_tool_speed_rel)  |gripper velocity| at T [m/s] (constant_acceleration)
#   phase_durations (+ phase_durations_rel)    [T1, T2] of accel_decel [s]
# `xfail: <reason>` marks a case that fails because of a known bug (strict: it must fail;
# when the bug is fixed, delete the key).
#
# Robots: a name from `robots:` below, or {one_joint: {...}} = a single joint (gravity 0 unless
# given, velocity limit 1e3, no acceleration limit, position range [-10, 10], tool at the frame
# origin unless `tool` is given). Joint values in `start`/`target` (the target gripper position is
# the tool position there). All numbers SI.
#
# Closed forms used (double integrator of acceleration a = effort / effective inertia):
#   bang-bang      T = 2 sqrt(d / a)                       (d <= v^2 / a)
#   trapezoid      T = d / v + v / a                        (d >  v^2 / a)
#   accel_decel    T = max(2 sqrt(d / a), 2 d / v)          (no cruise phase allowed)
#   constant_acc.  T = max(sqrt(2 d / a), 2 d / v)          (ends at speed 2 d / T, v0 = 0)
#   constant_acc. with v0 along the move: d = v0 T + a T^2 / 2
# The gantry is three orthogonal prismatic axes (z, x, y), so M is constant and diagonal:
# M_zz = 10 + 5 + 5 = 20 kg, M_xx = 5 + 5 = 10 kg, M_yy = 5 kg; a_z = 40 / 20 = 2, a_x = 100 / 10 =
# 10, a_y = 50 / 5 = 10 m/s^2; v_z = 10, v_x = 1.2, v_y = 10 m/s. Tool = (q_x, q_y, q_z).
# For a straight move d = (d_x, 0, d_z) in path parameter sigma: v_s = min_i v_i / |d_i|,
# a_s = min_i a_i / |d_i|, and the law-constrained times are the 1-D forms with d = 1, v_s, a_s;
# the free law is max_i of the per-axis times.

robots:
  gantry:
    name: gantry-zxy
    gravity: [0.0, 0.0, 0.0]
    joints:
      - {name: z, type: prismatic_z, limits: {position: [-5, 5], velocity: 10.0, effort: 40.0}, link: {mass: 10.0}}
      - {name: x, type: prismatic_x, limits: {position: [-5, 5], velocity: 1.2, effort: 100.0}, link: {mass: 5.0}}
      - {name: y, type: prismatic_x, alpha: 1.5707963267948966, limits: {position: [-5, 5], velocity: 10.0, effort: 50.0}, link: {mass: 5.0}}

cases:
  # ----- one joint, free law --------------------------------------------------------------------
  - name: bang_bang_prismatic_x
    remark: prismatic_x (the driven parameter is b, a shift along x); T = 2 sqrt(d m / F) = 2 sqrt(0.3 * 5 / 20)
    robot: {one_joint: {type: prismatic_x, mass: 5.0, effort: 20.0}}
    start: [0.0]
    target: [0.3]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 0.5477225575, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: downward_move
    remark: negative displacement (the bounds and the effort sign must work both ways); T = 2 sqrt(0.4 * 1 / 4)
    robot: {one_joint: {type: prismatic_z, mass: 1.0, effort: 4.0}}
    start: [0.0]
    target: [-0.4]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 0.6324555320, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: acceleration_limit_binds_before_effort
    remark: acceleration limit 2 below F / m = 100, so it and not the effort sets T = 2 sqrt(0.5 / 2) = 1
    robot: {one_joint: {type: prismatic_z, mass: 1.0, effort: 100.0, acceleration: 2.0}}
    start: [0.0]
    target: [0.5]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.0, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: revolute_trapezoid_velocity_limit
    remark: revolute_z, I_zz = 0.5, tau = 10 (a = 20), v = 1.5, theta = 2 > v^2 / a; T = 2 / 1.5 + 1.5 / 20, cruise at exactly v
    robot: {one_joint: {type: revolute_z, mass: 1.0, effort: 10.0, velocity: 1.5, inertia: [0.5, 0.5, 0.5, 0, 0, 0], tool: [0.3, 0, 0]}}
    start: [0.0]
    target: [2.0]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 40}
    expected: {cycle_time: 1.4083333333, rel_tol: 1.0e-3, status: Solve_Succeeded, peak_velocity: 1.5, peak_velocity_rel: 1.0e-6}

  - name: parallel_axis_com_offset
    remark: link COM 0.5 m off the revolute_z axis; I = I_zz + m r^2 = 0.1 + 4 * 0.25 = 1.1, tau = 11 (a = 10); T = 2 sqrt(0.9 / 10) = 0.6
    robot: {one_joint: {type: revolute_z, mass: 4.0, effort: 11.0, com: [0.5, 0, 0], inertia: [0.1, 0.1, 0.1, 0, 0, 0], tool: [0.3, 0, 0]}}
    start: [0.0]
    target: [0.9]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 0.6, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: armature_revolute_x
    remark: reflected motor inertia adds to M; revolute_x with I_xx = 0.2 + armature 0.3, tau = 5 (a = 10); T = 2 sqrt(0.4 / 10) = 0.4
    robot: {one_joint: {type: revolute_x, mass: 1.0, effort: 5.0, armature: 0.3, inertia: [0.2, 0.2, 0.2, 0, 0, 0], tool: [0, 0.3, 0]}}
    start: [0.0]
    target: [0.4]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 0.4, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: lift_against_gravity
    remark: vertical axis with gravity; up a1 = F/m - g = 10.19, braking a2 = F/m + g = 29.81; t1 = sqrt(2 d / (a1 (1 + a1/a2))), T = t1 (1 + a1/a2); the switch is off the mesh
    robot: {one_joint: {type: prismatic_z, mass: 1.0, effort: 20.0, gravity: [0, 0, -9.81]}}
    start: [0.0]
    target: [0.5]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 40}
    expected: {cycle_time: 0.3628790665, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: lower_with_gravity
    remark: the time reverse of lift_against_gravity (accelerate with gravity, brake against it) takes the same T
    robot: {one_joint: {type: prismatic_z, mass: 1.0, effort: 20.0, gravity: [0, 0, -9.81]}}
    start: [0.0]
    target: [-0.5]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 40}
    expected: {cycle_time: 0.3628790665, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: tiny_move
    remark: a 1 mm move (scaling of T, velocities and the law length floor); T = 2 sqrt(1e-3 * 2 / 10)
    robot: {one_joint: {type: prismatic_z, mass: 2.0, effort: 10.0}}
    start: [0.0]
    target: [1.0e-3]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 0.0282842712, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: start_and_target_on_position_limits
    remark: start at the lower and target at the upper position limit (bounds touching the fixed end points); T = 2 sqrt(2 * 1 / 1)
    robot: {one_joint: {type: prismatic_z, mass: 1.0, effort: 1.0, position: [-1.0, 1.0]}}
    start: [-1.0]
    target: [1.0]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 2.8284271247, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: odd_intervals_hermite_simpson
    remark: 15 intervals put the bang-bang switch inside an interval (a continuous control cannot jump there); measured error 7.4e-4, first order in h
    robot: {one_joint: {type: prismatic_z, mass: 2.0, effort: 10.0}}
    start: [0.0]
    target: [0.5]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 15}
    expected: {cycle_time: 0.6324555320, rel_tol: 1.5e-3, status: Solve_Succeeded}

  - name: odd_intervals_radau
    remark: as odd_intervals_hermite_simpson with Radau (degree 3); measured error 2.3e-4
    robot: {one_joint: {type: prismatic_z, mass: 2.0, effort: 10.0}}
    start: [0.0]
    target: [0.5]
    law: free
    transcription: {scheme: radau, intervals: 15, degree: 3}
    expected: {cycle_time: 0.6324555320, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: single_joint_path_law
    remark: >-
      a tool that can only move along z made the law's x and y rows identically 0 = 0; with one
      joint there were more equality rows than variables and IPOPT stopped at once
      (Not_Enough_Degrees_Of_Freedom). The law is now projected on the directions the tool can
      move in (transcription.motion_basis); the answer is the bang-bang T = 2 sqrt(0.5 * 2 / 10)
    robot: {one_joint: {type: prismatic_z, mass: 2.0, effort: 10.0}}
    start: [0.0]
    target: [0.5]
    law: path
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 0.6324555320, rel_tol: 1.0e-3, status: Solve_Succeeded}

  # ----- gantry, every law, closed forms --------------------------------------------------------
  # Move A: d = (1, 0, 1). Per axis: x trapezoid 1/1.2 + 1.2/10 = 0.9533, z bang-bang 2 sqrt(1/2).
  # Along the line: v_s = min(1.2, 10) = 1.2, a_s = min(10, 2) = 2: velocity-limited (1 > 1.2^2/2).
  - name: gantry_A_free
    remark: free law = slowest axis (z, bang-bang), T = 2 sqrt(1 / 2) = sqrt(2)
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 1.0, 0.0]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.4142135624, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: gantry_A_path_radau
    remark: path law synchronises the axes, x's velocity limit now binds; T = 1 / 1.2 + 1.2 / 2 = 1.4333 > T_free (strict ordering)
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 1.0, 0.0]
    law: path
    transcription: {scheme: radau, intervals: 20, degree: 3}
    expected: {cycle_time: 1.4333333333, rel_tol: 1.0e-3, status: Solve_Succeeded, peak_velocity: 1.2, peak_velocity_rel: 1.0e-6}

  - name: gantry_A_path_hermite_simpson
    remark: >-
      same as gantry_A_path_radau with Hermite-Simpson; failed (IPOPT Error_In_Step_Computation
      at 10, 16 and 20 intervals) while the law was imposed at the HS midpoints too; HS now
      imposes the law's position and velocity at the interval ends
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 1.0, 0.0]
    law: path
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.4333333333, rel_tol: 1.0e-3, status: Solve_Succeeded, peak_velocity: 1.2, peak_velocity_rel: 1.0e-6}

  - name: gantry_A_accel_decel
    remark: no cruise phase, so the peak path speed 2/T must stay <= 1.2; T = max(2 sqrt(1/2), 2 / 1.2) = 1.6667
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 1.0, 0.0]
    law: accel_decel
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.6666666667, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: gantry_A_constant_acceleration
    remark: >-
      v0 = 0; the gripper ends at speed 2 |d| / T and x's end speed 2 / T <= 1.2 binds: T = 2 / 1.2,
      equal to accel_decel here (velocity-limited); final gripper speed 2 sqrt(2) / T
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 1.0, 0.0]
    law: constant_acceleration
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.6666666667, rel_tol: 1.0e-3, status: Solve_Succeeded, final_tool_speed: 1.6970562748, final_tool_speed_rel: 1.0e-3}

  # Move B: d = (0.2, 0, 1): v_s = min(1.2/0.2, 10) = 6, a_s = min(10/0.2, 2) = 2: acceleration-limited.
  - name: gantry_B_free
    remark: z bang-bang dominates (x needs only 0.2867 s); T = sqrt(2)
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 0.2, 0.0]
    law: free
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.4142135624, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: gantry_B_path
    remark: acceleration-limited line, path = free = sqrt(2) (ordering with equality)
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 0.2, 0.0]
    law: path
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.4142135624, rel_tol: 1.0e-3, status: Solve_Succeeded}

  - name: gantry_B_accel_decel
    remark: bang-bang in sigma is the path optimum when no velocity limit binds, so T = sqrt(2), symmetric phases T1 = T2 = T / 2
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 0.2, 0.0]
    law: accel_decel
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.4142135624, rel_tol: 1.0e-3, status: Solve_Succeeded, phase_durations: [0.7071067812, 0.7071067812], phase_durations_rel: 1.0e-3}

  - name: gantry_B_constant_acceleration
    remark: >-
      the issue's "accel_decel <= constant_acceleration" is false: constant_acceleration does not
      brake, T = sqrt(2 / a_s) = 1 = T_accel_decel / sqrt(2); final gripper speed 2 |d| / T
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 0.2, 0.0]
    law: constant_acceleration
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 1.0, rel_tol: 1.0e-3, status: Solve_Succeeded, final_tool_speed: 2.0396078054, final_tool_speed_rel: 1.0e-3}

  - name: gantry_constant_acceleration_initial_velocity
    remark: >-
      z move of 1 m starting at v0 = 1 m/s along it (start not at rest): 1 = T + T^2 (a_z = 2),
      T = (sqrt(5) - 1) / 2; final speed v0 + a_z T = sqrt(5)
    robot: gantry
    start: [0.0, 0.0, 0.0]
    target: [1.0, 0.0, 0.0]
    law: constant_acceleration
    initial_velocity: [0.0, 0.0, 1.0]
    transcription: {scheme: hermite_simpson, intervals: 20}
    expected: {cycle_time: 0.6180339887, rel_tol: 1.0e-3, status: Solve_Succeeded, final_tool_speed: 2.2360679775, final_tool_speed_rel: 1.0e-3}
