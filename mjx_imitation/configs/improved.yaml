# The paper's experiment with these improvements:
#  * every via-point set learning plays or steps to keeps the servo's speed limit and the joint
#    ranges at every instant (learning.servo_limits, on by default);
#  * S_m over the control steps before a fall (a fall is priced once, by P_L);
#  * S_m of the motion (postures centred on each sequence's mean, evaluation.py), not Eq. 2's
#    mean-posture-dominated value; the Eq. 2 value is still measured beside it;
#  * Kohl & Stone's own normalised step (the adjustment vector scaled to a fixed length eta);
#  * the baseline's fit with the fall penalty, so its S_m (before a fall) cannot be won by falling;
#  * fall-penalty controls: for w_S = 0.2, 0.6, 1.0, runs that keep the distance weight and P_L
#    but lose the similarity (is the bias more than a fall penalty?);
#  * a graded fall term (a later fall costs less), so that a control whose other terms are
#    constant still ranks its trials by when they fall.
# Six weights instead of eleven keep the launch (50 runs with the controls) near an hour on the
# MuJoCo C engine of a 2-core CPU (docs/perf.md); the paper-settings sweep (paper.yaml) has all eleven.
seed: 0
motion: walk
checkpoint_every: 10
physics: {timestep: 0.005, iterations: 4, ls_iterations: 8, control_hz: 50.0}
trial:
  walking_steps: 10
learning:
  num_policies: 100
  num_updates: 100
  # The stock walk falls in 11.3% of its +-1.5 deg trials (4,500 at the full sweep's update 0;
  # of 400 trials: 2% at 1 deg, 27% at 2 deg): inside the 5-30% where falls carry information
  # about stability (the launch prints the rate at update 0).
  epsilon_deg: 1.5
  eta_deg: 3.0           # the whole step's length (kohl_stone): ~0.2 deg per parameter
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
  fall_term: graded      # a later fall costs less: the controls keep a gradient (evaluation.py)
sweep:
  w_s: [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
  runs_per_weight: 5
  baseline: true
  baseline_fit_updates: 10
  baseline_fit_policies: 1000
  baseline_fit_penalty: true
  baseline_fit_eta_deg: 6.0
  controls: [0.2, 0.6, 1.0]
demo:
  path: demonstrator
  format: auto
