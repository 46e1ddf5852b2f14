seed: 0
motion: walk
checkpoint_every: 4
devices: 1
physics:
  timestep: 0.005
  iterations: 4
  ls_iterations: 8
  control_hz: 50.0
  friction_scale: 1.0
  gain_scale: 1.0
trial:
  walking_steps: 4
learning:
  num_policies: 10
  num_updates: 12
  epsilon_deg: 1.0
  eta_deg: 3.0
  step_rule: kohl_stone
  significance_z: 2.0
  joints: []
  viapoints: []
evaluation:
  distance_scale_m: 0.16
  fall_penalty: 1.0
  fall_penalty_m: 0.16
  similarity: motion
  similarity_frames: before_fall
sweep:
  w_s:
  - 0.0
  - 1.0
  runs_per_weight: 5
  baseline: true
  baseline_fit_updates: 4
  baseline_fit_policies: 40
  baseline_fit_penalty: true
  baseline_fit_eta_deg: 6.0
  controls: []
demo:
  path: demonstrator
  format: auto
