"""Training configuration: dataclasses, YAML loading, ``--set key=value`` overrides, validation.

Static settings (array shapes: M, number of via-points, trial length, runs) and traced
hyperparameters (w_S, epsilon, eta) live side by side here, but the trainer keeps them apart: the
shapes are compile-time constants, the hyperparameters are arrays, so a w_S sweep is a vmap.

Every error is a :class:`~mjx_imitation.errors.ConfigError` naming the key, raised before any
compilation starts. Sizes that a launch allocates for before its first update (updates, policies,
runs, walking steps) are bounded by the ``MAX_*`` constants below.

A config file may share settings between sections with YAML anchors and merge keys: a top-level
key starting with ``x-`` holds the anchored mapping (such keys are not settings and are dropped),
and ``<<: *name`` merges it into a section, whose own keys win::

    x-small: &small {num_policies: 4, num_updates: 2}
    learning:
      <<: *small
      num_updates: 3
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any

import yaml

from mjx_imitation import resources, robot
from mjx_imitation.errors import ConfigError
from mjx_imitation.learning import step_rules


@dataclasses.dataclass(frozen=True)
class TrialConfig:
    """One trial (paper Sec. 5.2: "the robot walks 10 steps in one trial").

    walking_steps: steps the walk plays (the trial lasts walking_steps x step time).
    """

    walking_steps: int = 10


@dataclasses.dataclass(frozen=True)
class LearningConfig:
    """The Kohl & Stone policy gradient (paper Sec. 4.1, Eqs. 8-10).

    num_policies: M, perturbed via-point sets per update (paper: 100).
    num_updates: updates per learning run (paper: 100).
    epsilon_deg: perturbation size epsilon for every learned parameter (degrees).
    eta_deg: step size eta (degrees).
    step_rule: how the averages A+, A0, A- become a step (mjx_imitation.learning.step_rules): a rule
      registered in step_rules.RULES, packaged "paper" (Eq. 10: each parameter moves +-eta
      toward the side whose average beats both others), "kohl_stone" (Kohl & Stone 2004: the
      adjustment vector A+ - A-, 0 where A0 is best, scaled to the fixed total length eta) or
      "significant" (Eq. 10's +-eta, only where |A+ - A-| exceeds significance_z standard
      errors). The former "normalised" (length eta * sqrt(P)) is gone: asking for it is an error
      that names "kohl_stone".
    significance_z: z of "significant": a parameter moves only where |A+ - A-| > z SE(A+ - A-).
    servo_limits: keep every via-point set learning plays or steps to inside the servo's speed
      limit and the joint ranges at every instant (mjx_imitation.learning.servo_limits:
      perturbations and steps shortened joint by joint as far as the limits require). false: only
      the joint-range clip of the via-points themselves (the curve between them may break either
      limit, and the simulation then rate-limits the servo commands).
    joints: names of the learned joints; empty = every joint the motion file lists.
    viapoints: indices of the learned via-points; empty = all.
    """

    num_policies: int = 100
    num_updates: int = 100
    epsilon_deg: float = 2.0
    eta_deg: float = 1.0
    step_rule: str = "paper"
    significance_z: float = 2.0
    servo_limits: bool = True
    joints: tuple = ()
    viapoints: tuple = ()


@dataclasses.dataclass(frozen=True)
class EvaluationConfig:
    """E_L = w_S S_m + w_D D / distance_scale_m - P_L and E_M = D - P_M (paper Sec. 4.2).

    The paper leaves open how D (metres) is weighed against S_m (dimensionless, at most 1); here D
    enters E_L divided by distance_scale_m, the stock walk's distance in a trial (0.16 m for 10
    steps), so both terms are of order 1 at the start of learning.

    distance_scale_m: D's unit in E_L (m).
    fall_penalty: P_L, subtracted from E_L when the trial falls.
    fall_penalty_m: P_M, subtracted from E_M (metres) when the trial falls.
    similarity: the S_m that enters E_L: a kind registered in similarity.KINDS, packaged
      "posture" (Eq. 2) or "motion" (beyond the paper: the oscillating part of the postures, each
      sequence centred on its mean; evaluation.py).
    similarity_frames: "before_fall" (S_m over the control steps before a fall, so a fall is
      priced once, by P_L) or "all" (the paper-literal mean over the whole trial, where the
      frames of a lying robot count too).
    fall_term: how P_L prices a fall (evaluation.fall_term): "binary" (the paper's: P_L for any
      fall) or "graded" (P_L x (1 - upright fraction / 2): a later fall costs less, so trials
      that fall are ranked by when, and a fall-penalty control still has a gradient).
    """

    distance_scale_m: float = 0.16
    fall_penalty: float = 1.0
    fall_penalty_m: float = 0.16
    similarity: str = "posture"
    similarity_frames: str = "before_fall"
    fall_term: str = "binary"


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """The paper's experiment: w_S from 0.0 to 1.0, 5 runs each, plus the conventional baseline.

    w_s: the similarity weights (w_D = 1 - w_S).
    runs_per_weight: learning runs per weight (different seeds).
    baseline: include the conventional method (via-points first fitted to the demonstration by
      trial and error, then learned with w_S = 0), with runs_per_weight runs.
    baseline_fit_updates, baseline_fit_policies: the fit's trial-and-error budget, spent by the
      same policy gradient with E = S_m (w_S = 1, no fall penalty): updates x policies trials.
      The paper gives only the total (10,000 trials); 10 updates of 1,000 policies keep that total
      and run as large batches on a GPU (100 x 100 would be the same search with smaller steps).
    baseline_fit_penalty: subtract P_L from the fit's E = S_m when a trial falls (with S_m over
      the steps before a fall, a fit without it would prefer postures that fall early).
    baseline_fit_eta_deg: the fit's step eta (degrees); 0 = learning.eta_deg.
    controls: w_S values (each > 0) to give runs_per_weight fall-penalty control runs ("control
      w_S=0.6") that keep that w_S's weights and fall penalty but replace S_m by what it carries
      of falls alone (sweep.control_similarity): is the bias more than a fall penalty? [] = none.
    """

    w_s: tuple = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    runs_per_weight: int = 5
    baseline: bool = True
    baseline_fit_updates: int = 10
    baseline_fit_policies: int = 1000
    baseline_fit_penalty: bool = False
    baseline_fit_eta_deg: float = 0.0
    controls: tuple = ()


@dataclasses.dataclass(frozen=True)
class RobustnessConfig:
    """The robustness set a walk is replayed over (mjx_imitation.robustness): every combination of
    the scales and delays below, each condition starting with its own noise on the joint angles.

    friction, gain, mass: scales of the sliding friction, the servo gains and every body's mass and
      inertia. delay_ticks: control delays in servo updates. initial_noise_deg: standard deviation
      of the start's joint-angle noise (degrees). seed: the noise's seed.
    """

    friction: tuple = (0.8, 1.0, 1.2)
    gain: tuple = (0.8, 1.0, 1.2)
    mass: tuple = (0.9, 1.1)
    delay_ticks: tuple = (0, 1)
    initial_noise_deg: float = 0.5
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class RandomizeConfig:
    """Domain randomisation while learning (mjx_imitation.learning.randomize), off unless
    ``enabled``: each perturbed trial of an update plays under its own condition drawn from the
    run's key.

    friction, gain, mass: [low, high] of the uniform scales of the sliding friction, the servo
      gains and every body's mass and inertia. delay_ticks: [low, high] of the uniform integer
      control delay (servo updates). initial_noise_deg: standard deviation of the start's
      joint-angle noise (degrees).
    """

    enabled: bool = False
    friction: tuple = (0.8, 1.2)
    gain: tuple = (0.8, 1.2)
    mass: tuple = (0.9, 1.1)
    delay_ticks: tuple = (0, 1)
    initial_noise_deg: float = 0.5


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """The human demonstration whose walk biases learning.

    path: a recording (any format mocap.read knows), or "demonstrator" for the project's own
      procedural person walking at normal speed (written into the run directory).
    format: mocap format name or "auto".
    """

    path: str = "demonstrator"
    format: str = "auto"


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; written to DIR/config.yaml as resolved.

    chunks: how many chunks the runs are cut into, each a one-device program of ceil(R / chunks)
      runs (devices.ChunkProgram); 8 (the default) gives bitwise the same results on 1 to 8
      devices; 1 is one batch of every run, the widest batch a single GPU can take, whose results
      differ in the last bits from other chunk counts. Part of what a run computes, like seed.
      The MJX engine's setting; the MuJoCo C engine ignores it.
    engine: what plays the trials: "mjx" (MJX, one batched JAX program: fast on a GPU), "mujoco"
      (MuJoCo C through mujoco.rollout, one thread per core: fast on a CPU) or "auto" (the
      default: mjx when JAX sees a GPU, mujoco otherwise). A run's config.yaml records the engine
      it ran on, never "auto" (mjx_imitation.engines).
    engine_threads: the MuJoCo C engine's threads; 0 = one per core. The results do not depend
      on it, bit for bit.
    engine_memory_gb: the most trajectory memory (controls and sensor data, GB) the MuJoCo C
      engine holds at once; the trials of an update go through it in chunks that fit.
    evaluate_robustness: at the end of training, replay every run's final walk over the
      robustness set (robustness.run_replays, MuJoCo C) into metrics.json's ``robustness``.
    """

    seed: int = 0
    motion: str = "walk"
    checkpoint_every: int = 10
    devices: Any = 1
    chunks: int = 8  # = devices.CHUNKS (config is read before jax is imported)
    engine: str = "auto"
    engine_threads: int = 0
    engine_memory_gb: float = 2.0
    evaluate_robustness: bool = True
    physics: robot.PhysicsConfig = dataclasses.field(default_factory=robot.PhysicsConfig)
    trial: TrialConfig = dataclasses.field(default_factory=TrialConfig)
    learning: LearningConfig = dataclasses.field(default_factory=LearningConfig)
    evaluation: EvaluationConfig = dataclasses.field(default_factory=EvaluationConfig)
    sweep: SweepConfig = dataclasses.field(default_factory=SweepConfig)
    demo: DemoConfig = dataclasses.field(default_factory=DemoConfig)
    robustness: RobustnessConfig = dataclasses.field(default_factory=RobustnessConfig)
    randomize: RandomizeConfig = dataclasses.field(default_factory=RandomizeConfig)

    def to_dict(self) -> dict:
        return _to_plain(self)


def _to_plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [_to_plain(x) for x in obj]
    return obj


ENGINES = ("auto", "mjx", "mujoco")
INT_MIN, INT_MAX = -(2**31), 2**31 - 1
MAX_CONFIG_FILE_BYTES = 1 << 20  # a config is a few hundred bytes; this bounds what is read

# Upper bounds of the sizes a launch allocates for before its first update (the learning state,
# metrics.json and the batch of trials grow with them); each is 100x or more the paper's value.
MAX_NUM_UPDATES = 10_000  # learning.num_updates, sweep.baseline_fit_updates (paper: 100, 10)
# learning.num_policies, sweep.baseline_fit_policies (paper: 100, 1000); below this bound, the
# memory estimate of the batch (resources.check_launch) decides what fits the device
MAX_NUM_POLICIES = 10_000_000
MAX_RUNS_PER_WEIGHT = 1_000  # sweep.runs_per_weight (paper: 5)
MAX_RUNS = 10_000  # the runs of a launch: (weights + controls + baseline) x runs_per_weight (paper: 60)
MAX_RUN_UPDATES = 10_000_000  # runs x (fit + learning updates): the rows of the learning state
MAX_WALKING_STEPS = 1_000  # trial.walking_steps (paper: 10)
MAX_DEVICES = 4096  # devices, chunks
# Top-level keys of a config file with this prefix are not settings: they hold YAML anchors that
# sections merge in with merge keys (``<<: *name``), and are dropped when the file is read.
EXTENSION_PREFIX = "x-"


def _coerce(value, hint, key: str):
    """Check ``value`` against a field's type hint; returns the value in the field's type."""
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {value!r}")
        return _from_mapping(hint, value, key)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        lo, lo_text = (0, "0") if key in ("seed", "robustness.seed") else (INT_MIN, "-2**31")
        if not lo <= value <= INT_MAX:  # they go into int32 arrays and PRNG seeds
            raise ConfigError(f"{key}: must be an integer in [{lo_text}, 2**31 - 1], got {value}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    if hint is tuple:
        if isinstance(value, str) and "," in value:  # YAML reads 0.5,0.6 as one string
            raise ConfigError(f"{key}: expected a list, got {value!r}; a list is written in brackets, "
                              f"e.g. {key}=[{value}]")
        if isinstance(value, (int, float, str)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        return tuple(value)
    return value  # Any


def _from_mapping(cls, values: dict, prefix: str):
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    for key, value in values.items():
        full = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            hint = ""
            if not prefix and isinstance(value, dict):  # perhaps a mapping kept for merge keys
                hint = (f"; a mapping that sections merge in with '<<' goes under a key starting "
                        f"with {EXTENSION_PREFIX!r}, e.g. {EXTENSION_PREFIX}{key}")
            raise ConfigError(f"{full}: unknown key (known: {', '.join(names)}){hint}")
        kwargs[key] = _coerce(value, hints[key], full)
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise ConfigError(f"{prefix}: {err}" if prefix and not str(err).startswith(prefix) else str(err)) from None


def validate(cfg: TrainConfig) -> TrainConfig:
    """Range checks with the key in every message; returns cfg."""
    L, S, E = cfg.learning, cfg.sweep, cfg.evaluation
    checks = [
        (L.num_policies >= 2, f"learning.num_policies: M must be >= 2, got {L.num_policies}"),
        (L.num_updates >= 1, f"learning.num_updates: must be >= 1, got {L.num_updates}"),
        (L.epsilon_deg > 0, f"learning.epsilon_deg: epsilon must be > 0, got {L.epsilon_deg}"),
        (L.eta_deg > 0, f"learning.eta_deg: eta must be > 0, got {L.eta_deg}"),
        (L.step_rule != "normalised",
         "learning.step_rule: 'normalised' was removed (it scaled the step to eta * sqrt(P)); "
         "use 'kohl_stone' (Kohl & Stone's step of fixed length eta)"),
        (L.step_rule in step_rules.RULES, f"learning.{step_rules.unknown_message(L.step_rule)}"),
        (L.significance_z >= 0,  # finite: _coerce refuses inf and nan
         f"learning.significance_z: must be a finite number >= 0, got {L.significance_z}"),
        (len(S.w_s) >= 1 or S.baseline, "sweep.w_s: give at least one weight (or baseline: true)"),
        (S.runs_per_weight >= 1, f"sweep.runs_per_weight: must be >= 1, got {S.runs_per_weight}"),
        (S.baseline_fit_updates >= 1, f"sweep.baseline_fit_updates: must be >= 1, got {S.baseline_fit_updates}"),
        (S.baseline_fit_policies >= 2,
         f"sweep.baseline_fit_policies: must be >= 2, got {S.baseline_fit_policies}"),
        (cfg.trial.walking_steps >= 1, f"trial.walking_steps: must be >= 1, got {cfg.trial.walking_steps}"),
        (E.distance_scale_m > 0, f"evaluation.distance_scale_m: must be > 0, got {E.distance_scale_m}"),
        (E.fall_penalty >= 0, f"evaluation.fall_penalty: must be >= 0, got {E.fall_penalty}"),
        (E.fall_penalty_m >= 0, f"evaluation.fall_penalty_m: must be >= 0, got {E.fall_penalty_m}"),
        (cfg.checkpoint_every >= 1, f"checkpoint_every: must be >= 1, got {cfg.checkpoint_every}"),
        (cfg.chunks >= 1, f"chunks: must be >= 1, got {cfg.chunks}"),
        (cfg.engine in ENGINES, f"engine: expected one of {', '.join(ENGINES)}, got {cfg.engine!r}"),
        (0 <= cfg.engine_threads <= 4096, f"engine_threads: must be 0 (one per core) or a thread count "
                                          f"up to 4096, got {cfg.engine_threads}"),
        (0.001 <= cfg.engine_memory_gb <= 65536, f"engine_memory_gb: must be in [0.001, 65536] GB, "
                                                 f"got {cfg.engine_memory_gb}"),
    ]
    for ok, message in checks:
        if not ok:
            raise ConfigError(message)
    _validate_sizes(cfg)
    _validate_evaluation(cfg)
    _validate_robustness(cfg.robustness)
    _validate_randomize(cfg.randomize)
    for i, w in enumerate(S.w_s):
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0.0 <= w <= 1.0:
            raise ConfigError(f"sweep.w_s[{i}]: w_S must be a number in [0, 1], got {w!r}")
    for i, v in enumerate(L.viapoints):
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ConfigError(f"learning.viapoints[{i}]: expected a via-point index >= 0, got {v!r}")
    for i, j in enumerate(L.joints):
        if j not in robot.JOINT_NAMES:
            raise ConfigError(f"learning.joints[{i}]: unknown joint {j!r}")
    for name, values in (("learning.joints", L.joints), ("learning.viapoints", L.viapoints)):
        for i, v in enumerate(values):  # a parameter listed twice would be learned twice
            first = values.index(v)
            if first != i:
                raise ConfigError(f"{name}[{i}]: {v!r} is listed twice (also {name}[{first}])")
    d = cfg.devices
    if not (d == "all" or (isinstance(d, int) and not isinstance(d, bool) and d >= 1)):
        raise ConfigError(f"devices: expected a number >= 1 or 'all', got {d!r}")
    return cfg


def _validate_sizes(cfg: TrainConfig) -> None:
    """The upper bounds (MAX_*) of what a launch allocates for before its first update."""
    L, S = cfg.learning, cfg.sweep
    for key, value, limit in (("learning.num_updates", L.num_updates, MAX_NUM_UPDATES),
                              ("learning.num_policies", L.num_policies, MAX_NUM_POLICIES),
                              ("sweep.runs_per_weight", S.runs_per_weight, MAX_RUNS_PER_WEIGHT),
                              ("sweep.baseline_fit_updates", S.baseline_fit_updates, MAX_NUM_UPDATES),
                              ("sweep.baseline_fit_policies", S.baseline_fit_policies, MAX_NUM_POLICIES),
                              ("trial.walking_steps", cfg.trial.walking_steps, MAX_WALKING_STEPS),
                              ("chunks", cfg.chunks, MAX_DEVICES)):
        if value > limit:
            raise ConfigError(f"{key}: must be at most {limit}, got {value}")
    d = cfg.devices
    if isinstance(d, int) and not isinstance(d, bool) and d > MAX_DEVICES:
        raise ConfigError(f"devices: must be at most {MAX_DEVICES}, got {d}")
    runs = (len(S.w_s) + len(S.controls) + bool(S.baseline)) * S.runs_per_weight
    if runs > MAX_RUNS:
        raise ConfigError(f"sweep: {runs} runs ({len(S.w_s)} w_s + {len(S.controls)} controls"
                          f"{' + baseline' if S.baseline else ''}, x {S.runs_per_weight} runs_per_weight), "
                          f"more than the {MAX_RUNS} a launch may have")
    updates = L.num_updates + (S.baseline_fit_updates if S.baseline else 0)
    if runs * updates > MAX_RUN_UPDATES:
        raise ConfigError(f"learning.num_updates: {runs} runs x {updates} updates = {runs * updates}, more "
                          f"than the {MAX_RUN_UPDATES} run-updates a launch may hold")


def _validate_evaluation(cfg: TrainConfig) -> None:
    """The S_m choices and the sweep's additions."""
    from mjx_imitation import evaluation
    from mjx_imitation.similarity import KINDS

    E, S = cfg.evaluation, cfg.sweep
    if E.similarity not in KINDS:
        raise ConfigError(f"evaluation.similarity: expected one of {', '.join(KINDS.names())}, "
                          f"got {E.similarity!r}")
    if E.similarity_frames not in evaluation.SIMILARITY_FRAMES:
        raise ConfigError(f"evaluation.similarity_frames: expected one of "
                          f"{', '.join(evaluation.SIMILARITY_FRAMES)}, got {E.similarity_frames!r}")
    if E.fall_term not in evaluation.FALL_TERMS:
        raise ConfigError(f"evaluation.fall_term: expected one of {', '.join(evaluation.FALL_TERMS)}, "
                          f"got {E.fall_term!r}")
    for i, w in enumerate(S.controls):
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0.0 < w <= 1.0:
            raise ConfigError(f"sweep.controls[{i}]: a control's w_S must be a number in (0, 1], got {w!r}")
    if len(set(S.controls)) != len(S.controls):
        raise ConfigError(f"sweep.controls: a w_S is listed twice: {list(S.controls)}")
    if not S.baseline_fit_eta_deg >= 0:  # finite: _coerce refuses inf and nan
        raise ConfigError(f"sweep.baseline_fit_eta_deg: must be >= 0 (0 = learning.eta_deg), "
                          f"got {S.baseline_fit_eta_deg}")


def registry_help() -> dict[str, str]:
    """The help texts of the keys whose values name registry entries, built from the registries
    as they stand now: {"learning.step_rule": ..., "evaluation.similarity": ...}."""
    from mjx_imitation.similarity import kinds

    return {"learning.step_rule": "how the averages A+, A0, A- become a step "
                                  "(mjx_imitation.learning.step_rules): " + step_rules.choices_text(),
            "evaluation.similarity": "the S_m that enters E_L: " + kinds.choices_text()}


def _validate_robustness(r: RobustnessConfig) -> None:
    for name, values, lo, hi in (("friction", r.friction, 0.05, 20.0), ("gain", r.gain, 0.05, 20.0),
                                 ("mass", r.mass, 0.05, 20.0)):
        if not values:
            raise ConfigError(f"robustness.{name}: give at least one scale")
        for i, v in enumerate(values):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi):
                raise ConfigError(f"robustness.{name}[{i}]: a scale must be a number in [{lo}, {hi}], got {v!r}")
    if not r.delay_ticks:
        raise ConfigError("robustness.delay_ticks: give at least one delay")
    for i, v in enumerate(r.delay_ticks):
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 50:
            raise ConfigError(f"robustness.delay_ticks[{i}]: a delay must be an integer in [0, 50] servo "
                              f"updates, got {v!r}")
    if not 0 <= r.initial_noise_deg <= 10:
        raise ConfigError(f"robustness.initial_noise_deg: must be in [0, 10] degrees, got {r.initial_noise_deg}")
    count = len(r.friction) * len(r.gain) * len(r.mass) * len(r.delay_ticks)
    if count > 4096:
        raise ConfigError(f"robustness: {count} conditions, more than the 4096 a replay may have")


def _validate_randomize(r: RandomizeConfig) -> None:
    for name, bounds, lo, hi, kind in (("friction", r.friction, 0.05, 20.0, "scale"),
                                       ("gain", r.gain, 0.05, 20.0, "scale"),
                                       ("mass", r.mass, 0.05, 20.0, "scale"),
                                       ("delay_ticks", r.delay_ticks, 0, 50, "delay")):
        integer = kind == "delay"
        ok = len(bounds) == 2 and all(
            not isinstance(v, bool) and isinstance(v, int if integer else (int, float)) and lo <= v <= hi
            for v in bounds)
        if not ok or bounds[0] > bounds[1]:
            what = "integers" if integer else "numbers"
            raise ConfigError(f"randomize.{name}: expected [low, high], {what} with {lo} <= low <= high <= {hi}, "
                              f"got {list(bounds)!r}")
    if not 0 <= r.initial_noise_deg <= 10:
        raise ConfigError(f"randomize.initial_noise_deg: must be in [0, 10] degrees, got {r.initial_noise_deg}")


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b=value`` -> (["a", "b"], value parsed as YAML)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"--set {text!r}: empty key")
    try:
        value = yaml.load(raw, Loader=_ConfigLoader) if raw.strip() else ""  # noqa: S506 (SafeLoader)
    except yaml.YAMLError:
        value = raw
    except Exception as err:  # noqa: BLE001 (nesting too deep, an integer too long, ...)
        raise ConfigError(f"--set {key}: not a valid value: {resources.parse_failure(err)}") from None
    return key.split("."), value


class _ConfigLoader(resources.StrictYamlLoader):
    """The motion files' strict loader (duplicate keys refused, ``1e-3`` a number), its message
    naming the first occurrence's line. Merge keys (``<<: *anchor``) merge the anchored mapping
    into the one that holds them (its own keys win); a key given twice is still refused."""

    def duplicate_key_message(self, key, first):
        return f"duplicate key {key!r} (also line {first.line + 1})"


def _read_tree(path: Path) -> dict:
    """A config file's mapping; ConfigError (one line) for anything that is not a small YAML text
    file holding a mapping with unique keys."""
    try:
        if path.is_dir():
            raise ConfigError(f"{path}: is a directory, not a config file")
        if path.exists() and not path.is_file():
            raise ConfigError(f"{path}: not a regular file (expected a YAML config file)")
        size = path.stat().st_size
        if size > MAX_CONFIG_FILE_BYTES:
            raise ConfigError(f"{path}: {size} bytes, over the {MAX_CONFIG_FILE_BYTES} bytes a config "
                              "file may have")
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a text file (byte 0x{err.object[err.start]:02x} at offset "
                          f"{err.start} is not UTF-8)") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the config file: {err.strerror or err}") from None
    try:
        tree = yaml.load(text, Loader=_ConfigLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise ConfigError(f"{where}: not valid YAML: {err.problem or err.context}") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    except Exception as err:  # noqa: BLE001 (nesting too deep, an integer too long, ...)
        raise ConfigError(f"{path}: not valid YAML: {resources.parse_failure(err)}") from None
    if tree is None:
        raise ConfigError(f"{path}: empty config; name configs/paper.yaml or configs/quick.yaml")
    if not isinstance(tree, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return {k: v for k, v in tree.items() if not (isinstance(k, str) and k.startswith(EXTENSION_PREFIX))}


def _set_path(tree: dict, path: list[str], value) -> None:
    node = tree
    for part in path[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"{'.'.join(path)}: {part} is not a section")
        node = child
    node[path[-1]] = value


def load(source=None, overrides=()) -> TrainConfig:
    """A validated TrainConfig from a YAML path, a dict, a TrainConfig or None (defaults).

    ``overrides``: ``"key.sub=value"`` strings or a dict ``{"key.sub": value}``, applied last.
    """
    if isinstance(source, TrainConfig):
        tree = source.to_dict()
    elif isinstance(source, dict):
        tree = _deep_copy(source)
    elif source is None:
        tree = {}
    else:
        tree = _read_tree(Path(source))
    items = overrides.items() if isinstance(overrides, dict) else [parse_override(o) for o in overrides]
    for key, value in items:
        _set_path(tree, key.split(".") if isinstance(key, str) else key, value)
    return validate(_from_mapping(TrainConfig, tree, ""))


def _deep_copy(tree):
    if isinstance(tree, dict):
        return {k: _deep_copy(v) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_deep_copy(v) for v in tree]
    return tree


def dump(cfg: TrainConfig) -> str:
    return yaml.safe_dump(cfg.to_dict(), sort_keys=False)
