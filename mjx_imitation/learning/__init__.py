"""Learning the walk: Kohl & Stone's policy gradient (paper Sec. 4.1) and the batched w_S sweep.

* :mod:`mjx_imitation.learning.policy_gradient`: the paper's Eqs. 8-10 as an ask/tell pair of pure
  functions (perturbations, the averages A+, A0, A-, the step);
* :mod:`mjx_imitation.learning.step_rules`: how the averages become a step, as optax
  ``GradientTransformation`` chains (``paper``, ``kohl_stone``, ``significant``; registry
  ``RULES``);
* :mod:`mjx_imitation.learning.servo_limits`: a via-point curve's exact speed and angle extremes
  and the projection that keeps every set learning plays or steps to inside the servo's limits;
* :mod:`mjx_imitation.learning.randomize`: domain randomisation, each perturbed trial under its
  own condition;
* :mod:`mjx_imitation.learning.update_metrics`: what one update measures per run and the fields'
  order;
* :mod:`mjx_imitation.learning.sweep`: the parameter layout, the runs (w_S groups, controls,
  baseline), the engine-free learner and every run's update at once as one batched MJX program;
* :mod:`mjx_imitation.learning.sweep_mujoco`: the same update on the MuJoCo C engine.

Nothing is imported here: import the module you need (``from mjx_imitation.learning import
sweep``). The launch itself is :func:`mjx_imitation.train.train`.
"""
