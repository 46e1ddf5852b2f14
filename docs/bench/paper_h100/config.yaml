seed: 0
motion: walk
checkpoint_every: 10
devices: 1
chunks: 1
engine: mjx
engine_threads: 0
engine_memory_gb: 2.0
evaluate_robustness: true
physics:
  timestep: 0.005
  iterations: 4
  ls_iterations: 8
  control_hz: 50.0
  friction_scale: 1.0
  gain_scale: 1.0
trial:
  walking_steps: 10
learning:
  num_policies: 100
  num_updates: 100
  epsilon_deg: 2.0
  eta_deg: 1.0
  step_rule: paper
  significance_z: 2.0
  servo_limits: true
  joints: []
  viapoints: []
evaluation:
  distance_scale_m: 0.16
  fall_penalty: 1.0
  fall_penalty_m: 0.16
  similarity: posture
  similarity_frames: all
  fall_term: binary
sweep:
  w_s:
  - 0.0
  - 0.1
  - 0.2
  - 0.3
  - 0.4
  - 0.5
  - 0.6
  - 0.7
  - 0.8
  - 0.9
  - 1.0
  runs_per_weight: 5
  baseline: true
  baseline_fit_updates: 10
  baseline_fit_policies: 1000
  baseline_fit_penalty: false
  baseline_fit_eta_deg: 0.0
  controls: []
demo:
  path: demonstrator
  format: auto
robustness:
  friction:
  - 0.8
  - 1.0
  - 1.2
  gain:
  - 0.8
  - 1.0
  - 1.2
  mass:
  - 0.9
  - 1.1
  delay_ticks:
  - 0
  - 1
  initial_noise_deg: 0.5
  seed: 0
randomize:
  enabled: false
  friction:
  - 0.8
  - 1.2
  gain:
  - 0.8
  - 1.2
  mass:
  - 0.9
  - 1.1
  delay_ticks:
  - 0
  - 1
  initial_noise_deg: 0.5
