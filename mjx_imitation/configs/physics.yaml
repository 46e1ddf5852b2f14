# Physics settings of the simulated robot (section `physics:` of every config).
# `mjx-imitation play/bench --config configs/physics.yaml` reads this section; the values here are
# the defaults of mjx_imitation.robot.PhysicsConfig (a test checks that they agree).
physics:
  # 5 ms: the stiffest dynamics are the servos (kp 10 N m/rad on 5e-4 kg m^2 reflected inertia,
  # ~22 Hz) and the contacts (MuJoCo's default 20 ms time constant needs a step <= 10 ms); 5 ms is
  # stable for both with implicitfast and 2.5x cheaper than MuJoCo's default 2 ms.
  timestep: 0.005
  # Newton converges in 2-3 iterations on foot-floor contacts; MJX always runs the full count.
  iterations: 4
  # Line-search iterations, also a fixed cost in MJX.
  ls_iterations: 8
  # 50 Hz: a hobby servo's 20 ms PWM frame; via-point targets are sampled at this rate.
  control_hz: 50.0
  # Robustness variants: multiply sliding friction (0.8) and servo gains (kp, kv).
  friction_scale: 1.0
  gain_scale: 1.0
