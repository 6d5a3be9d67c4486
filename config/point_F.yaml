# ROS 2 parameters of the sdfric_ros nodes at Table 2 point F (tau = 0.0005 s, kp = 0.1 N m/rad);
# otherwise identical to config/sdfric.yaml (generated from it and config/paper.yaml).
#   <exe> --ros-args --params-file config/point_F.yaml
/**:
  ros__parameters:
    # the disk (plant integrates it; monitor computes the theory from it)
    inertia: 7.58e-5          # m [kg m^2]
    viscous_damping: 1.0e-4   # b [N m s]
    coulomb_friction: 1.05e-2 # fC [N m]
    initial_position: 0.4     # x0 [rad]
    initial_velocity: 0.0     # v0 [rad/s]
    static_friction: -1.0     # fS [N m] breakaway torque; -1: equal to coulomb_friction
    # the controller (monitor: for the theory)
    sample_period: 0.0005     # tau [s]; sim mode: the lockstep step (read-only)
    kp: 0.1                   # [N m/rad], tunable at run time
    setpoint: 0.0             # x_d [rad], tunable at run time
    max_effort: .inf          # torque clamp [N m]; the paper has none
    kd: 0.0                   # derivative gain [N m s/rad] (backward difference); 0: the P law
    input_delay: 0.0          # the drive's delay [s]: a command acts this long after its sample
    position_quantum: 0.0     # encoder step [rad] of the published position; 0: exact
    joint_name: disk_joint
    time_mode: sim            # sim (lockstep, /clock from the plant) | realtime (wall clock)
    diagnostic_period: 0.25   # [s]
    # controller
    autostart: true           # configure + activate at start; false: a lifecycle node waiting for transitions
    # plant
    publish_period: 5.0e-4    # realtime mode: /joint_states period [s]
    command_timeout: 0.1      # watchdog [s]: no command -> torque 0
    position_noise: 0.0       # encoder noise std [rad] before quantization; 0: none
    noise_seed: 0             # its seed (the sequence of sdfric simulate's)
    position_limit: 1.0e+6    # divergence guard [rad]: torque off beyond it until ~/reset
    velocity_limit: 1.0e+6    # divergence guard [rad/s]
    sim_duration: 0.0         # sim mode: stop at this simulated time [s]; 0 = run for ever
    wait_for_nodes: "controller, monitor"  # sim mode: before sample 0, wait for these nodes' readers
    min_subscribers: 0        # sim mode: further /joint_states readers to wait for (a recorder, a collector)
    clock_period: 0.1         # sim mode: /clock every this much simulated time [s]; 0 = every sample
    resend_period: 0.05       # sim mode: re-publish the waiting state after this [s]
    # monitor
    velocity_amplitude: 32.4593  # describing-function V [rad/s] (Table 1)
    hysteresis: 0.0           # envelope estimator [rad]; 0: automatic (8 sigma-hat or 3 encoder counts)
    noise: -1.0               # position noise sigma [rad]; -1: estimated from the data, 0: noise-free
    controller_node: /controller  # the theory follows this controller's kp, kd, setpoint, sample_period
    plant_node: /plant        # realtime: the theory uses this plant's measured loop delay
    rest_time: 0.05           # envelope estimator [s]
    # recording (monitor; read-only): record:=true writes a new bag under bag_dir per run
    record: false
    bag_dir: bags
    record_topics: ["/joint_states", "/effort_controller/commands", "/diagnostics"]
    compression: zstd         # MCAP chunk compression: zstd | none
    chunk_size: 1048576       # uncompressed bytes per chunk
    flush_period: 1.0         # [s] at most this much is lost on SIGKILL
    max_bag_size: 0           # split into a new file at this many bytes (0: never; else >= 86016)
    max_bag_duration: 0.0     # split into a new file after this long [s] (0: never)
    max_cache_size: 104857600 # bytes waiting for the disk; beyond, messages are dropped and counted
