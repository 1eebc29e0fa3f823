# IPSO-SQP solver options (auv_bangbang.solver.SolverOptions); pass with
#   auv-bangbang solve f8 --options config/solver.yaml
# Paper settings: swarm 30, c1 = c2 = 2.1, stall 1e-4 over 10 iterations, 4 initial switches.
solver:
  n_particles: 30
  c1: 2.1
  c2: 2.1
  max_iterations: 200
  stall_tol: 1.0e-4
  stall_iterations: 10
  velocity_clamp: 0.2
  sqp_mode: exact          # exact | penalty (Eq. 13)
  penalty_weight: 1000.0   # Eq. 13 weight, penalty mode
  swarm_penalty: norm      # norm | squared (Eq. 13)
  swarm_penalty_weight: 10.0
  initial_switches: 4
  max_switches: 8
  first_signs: [1, -1]
