# Parameters of the auv_bangbang nodes:
#   ros2 run auv_bangbang sim_node --ros-args --params-file config/auv_bangbang.yaml
# The /** block is read by every node, so the simulator and the planner use one model, and
# the planner and the controller one guidance.
/**:
  ros__parameters:
    guidance: closed_loop     # closed_loop (replan every second on what a Kalman filter learns) | open_loop (plan once: the paper)
    model: paper              # paper | paper_literal | remus100 | fossen_remus100
    model_constants: [""]     # e.g. ["thrust=800"] (paper) or ["B=306"] (remus100)
    fin_limit_deg: 7.0        # stern plane limit (deg)
    start_depth: 50.0         # m, positive down
    start_speed: 0.0          # m/s; 0 = model default (paper 6.901, remus100 1.544, fossen_remus100 1.5449)
    start_pitch_deg: 0.0      # deg, nose-up positive

sim_node:
  ros__parameters:
    integration_step: 0.005   # s (RK4)
    odom_rate: 20.0           # Hz of simulated time
    real_time_factor: 1.0     # simulated s per wall s
    lockstep: false           # true: each step waits for a fin command (controller at odom_rate)
    lockstep_timeout: 0.5     # s of wall time
    stop_at_surface: true
    world_frame: odom_ned
    body_frame: base_link_frd
    start_paused: false       # true: simulated time frozen until auv/sim/pause {data: false}
    truth_model: ""           # the vehicle's model family if not the shared model's, e.g. fossen_remus100

planner_node:
  ros__parameters:
    use_sim_time: true        # stamps of plans from a given pose follow sim_node's /clock
    target_depth: 0.0         # m: the nest
    target_pitch_deg: 10.0    # deg at the nest
    path_spacing: 0.1         # s between poses of the returned path
    world_frame: odom_ned
    max_pitch_deg: -1.0       # deg: |pitch| bound along plans (a hold arc rides it); 0 = none, -1 = the model's (remus100 30)
    # the guidance's options (replan_period, replan_freeze, estimator, final_arc_margin_deg,
    # ...) default to the preset's values: docs/parameters.md
    # IPSO-SQP (paper: swarm 30, c1 = c2 = 2.1, arcs [1e-6, 30] s; the stop: 1e-4 over 4
    # iterations, where the full search waits 10: the incumbent's schedule is screened too)
    n_particles: 30
    c1: 2.1
    c2: 2.1
    arc_lower: 1.0e-6         # s
    arc_upper: 0.0            # s; 0 = model default (paper 30, remus100 100; x depth/50 m below 50 m)
    initial_switches: 1       # the paper starts at 4; 1 is the known answer's structure
    max_switches: 3
    stall_tol: 1.0e-4
    stall_iterations: 4
    max_iterations: 200
    first_signs: [-1.0, 1.0]  # -1: nose-up fin first (the surfacing answer), then +1
    n_screen: 4
    n_cuts: 0
    seed: 0
    time_budget: 30.0         # s of wall time per solve
    solver_threads: 2         # threads of the structure search (same plans)

pid_node:
  ros__parameters:
    use_sim_time: true        # control rate and timeouts in simulated time (sim_node's /clock)
    # mode, kp, ki, kd, reference_rate and pitch_filter_tau default to the guidance's
    # controller: closed_loop flies the fin schedule plus a low-gain pitch loop on the filtered
    # pitch (feedforward_pid, kp -3, ki 0, kd 0, pitch_filter_tau 2 s);
    # open_loop a PID with the gains `auv-bangbang tune-pid` finds on the paper plan (pid,
    # -313.2759, -694.9364, -974.6753). Set them here to fly others, e.g. from
    # `auv-bangbang tune-pid --write FILE.yaml`.
    derivative_tau: 0.0       # s
    fin_limit_deg: 7.0
    idle_fin_deg: 0.0
    control_rate: 20.0        # Hz
    average_feedforward: true  # feed forward the schedule's mean over each 1/control_rate hold
    odom_timeout: 0.5         # s
    control_on_odometry: false  # true with sim_node lockstep: command on each odometry message
    surface_depth: 0.0        # m
