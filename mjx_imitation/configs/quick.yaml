# A small sweep that finishes on 2 CPU cores in a few minutes (what `make demo` runs): three
# weights and the baseline, 2 runs each, M = 15, 6 updates, 4 walking steps per trial (8 runs x 16
# trials = 128 rollouts per update; the XLA:CPU deadlock that held this at 56 is mended,
# docs/cpu_deadlock.md). M = 6 left about 2 trials per parameter and sign, mostly noise.
seed: 0
motion: walk
checkpoint_every: 2
trial:
  walking_steps: 4
learning:
  num_policies: 15
  num_updates: 6
  epsilon_deg: 3.0
  eta_deg: 1.5
sweep:
  w_s: [0.0, 0.6, 1.0]
  runs_per_weight: 2
  baseline: true
  baseline_fit_updates: 2
  baseline_fit_policies: 16
demo:
  path: demonstrator
