# The paper's verification setup in SI units.
# Table 1 (left): the disk of the experimental rig; Table 2: the control parameters A-F.
disk:
  inertia: 7.58e-5          # m = 758 g cm^2 [kg m^2]
  viscous_damping: 1.0e-4   # b = 0.1 mN m s [N m s]
  coulomb_friction: 1.05e-2 # fC = 10.5 mN m [N m]
initial:
  position: 0.4             # x0 [rad]
  velocity: 0.0             # v0 [rad/s]
control:
  setpoint: 0.0             # x_d [rad]
  max_effort: .inf          # torque clamp [N m]; the paper has none
describing_function:
  # Velocity amplitude V of Sec. 3.2 [rad/s]: Table 1 (right) fixes V = v0 = 32.4593 rad/s,
  # i.e. b_c = 4 fC / (pi V) = 0.41187 mN m s.  "self_consistent" solves V = x0 omega_d per point.
  velocity_amplitude: 32.4593
run:
  duration: 5.0             # simulated time per point [s]
points:                     # Table 2
  A: {sample_period: 2.0e-3,  kp: 0.5}
  B: {sample_period: 1.25e-3, kp: 0.75}
  C: {sample_period: 4.0e-3,  kp: 0.285}
  D: {sample_period: 0.33e-3, kp: 0.6}
  E: {sample_period: 1.5e-3,  kp: 0.3}
  F: {sample_period: 0.5e-3,  kp: 0.1}
