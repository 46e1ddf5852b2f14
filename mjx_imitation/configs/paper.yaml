# The paper's experiment (Takahashi et al. 2015, Sec. 5.2): w_S from 0.0 to 1.0, 5 learning runs
# each, 100 updates of M = 100 perturbed via-point sets, 10 walking steps per trial, plus the
# conventional baseline (fitted to the demonstration by 10 x 1,000 = 10,000 trials, then learned
# with w_S = 0). Meant for the GPU: 60 runs x 101 trials = 6,060 rollouts per update.
seed: 0
motion: walk
checkpoint_every: 10
physics: {timestep: 0.005, iterations: 4, ls_iterations: 8, control_hz: 50.0}
trial:
  walking_steps: 10
learning:
  num_policies: 100      # M
  num_updates: 100
  epsilon_deg: 2.0       # perturbation of every learned angle
  eta_deg: 1.0           # step of Eq. 10
  step_rule: paper       # Eq. 10; or kohl_stone (|step| = eta), significant (|A+ - A-| > z SE)
  joints: []             # [] = every joint the walk file lists (legs and arms, 14)
  viapoints: []          # [] = all 15
evaluation:
  distance_scale_m: 0.16 # D enters E_L as D / 0.16 m (the stock walk's distance in a trial)
  fall_penalty: 1.0      # P_L
  fall_penalty_m: 0.16   # P_M
  similarity: posture    # Eq. 2 (or motion: the centred variant, evaluation.py)
  similarity_frames: all # the paper-literal mean over the whole trial (or before_fall)
sweep:
  w_s: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
  runs_per_weight: 5
  baseline: true
  baseline_fit_updates: 10     # x 1000 policies = the paper's 10,000 trials
  baseline_fit_policies: 1000
demo:
  path: demonstrator     # the project's procedural person walking at normal speed; or a recording
  format: auto
