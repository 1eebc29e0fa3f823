# Parameters of the auv_bangbang nodes:
#   ros2 run auv_bangbang sim_node --ros-args --params-file config/auv_bangbang.yaml
# The /** block is read by every node, so the simulator and the planner use one model.
/**:
  ros__parameters:
    model: paper              # paper | paper_literal | remus100
    model_constants: [""]     # e.g. ["thrust=800"] (paper) or ["B=306"] (remus100)
    fin_limit_deg: 7.0        # stern plane limit (deg)
    start_depth: 50.0         # m, positive down
    start_speed: 0.0          # m/s; 0 = model default (paper 6.901, remus100 1.544)
    start_pitch_deg: 0.0      # deg, nose-up positive

sim_node:
  ros__parameters:
    integration_step: 0.005   # s (RK4)
    odom_rate: 20.0           # Hz of simulated time
    real_time_factor: 1.0     # simulated s per wall s
    stop_at_surface: true
    world_frame: odom_ned
    body_frame: base_link_frd
