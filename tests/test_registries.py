"""The registries at the extension points: similarity kinds, step rules, demonstrator motions.

A toy similarity kind and a toy motion are registered from this file alone (the motion's robot
via-point file is written by the test) and run through a tiny training launch and a
segmentation; every registration is undone on leaving its ``with`` block.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from conftest import PROJECT_ROOT, demo_recording
from mjx_imitation import config, demonstrator as dm, playback, train
from mjx_imitation import segmentation as sg
from mjx_imitation.demonstrator import motions
from mjx_imitation.errors import ConfigError
from mjx_imitation.learning import policy_gradient as pg, step_rules, sweep
from mjx_imitation.registry import Registry, RegistryError
from mjx_imitation.report import write_report
from mjx_imitation.similarity import KINDS, SimilarityKind
from mjx_imitation.similarity.kinds import posture_similarity

QUICK = PROJECT_ROOT / "configs" / "quick.yaml"
TINY = ["engine=mujoco", "learning.num_policies=4", "learning.num_updates=2", "trial.walking_steps=2",
        "checkpoint_every=1", "sweep.w_s=[0.6]", "sweep.runs_per_weight=1", "sweep.baseline=false",
        "evaluate_robustness=false"]


def _affine(robot_phi, target_phi, weights):
    """A toy kind: 2 S_posture - 1 (so that its value follows from the posture kind's)."""
    return 2.0 * posture_similarity(robot_phi, target_phi, weights) - 1.0


TOY_KIND = SimilarityKind("affine", _affine, "affine, 2 S - 1", "S affine", "2 x Eq. 2 - 1")


# ------------------------------------------------------------------------------ the registry

def test_registry_registers_in_order_and_refuses_bad_names():
    reg = Registry("thing")
    a = SimilarityKind("a", _affine, "a", "A", "a")
    reg.register(a)
    with reg.registered(SimilarityKind("b", _affine, "b", "B", "b")):
        assert reg.names() == ("a", "b") and "b" in reg
    assert reg.names() == ("a",) and reg["a"] is a
    with pytest.raises(RegistryError, match=r"^thing 'a' is already registered$"):
        reg.register(a)
    with pytest.raises(RegistryError, match=r"^thing name 'Bad-name': expected lower-case letters, digits "
                                            r"and underscores, starting with a letter$"):
        reg.register(SimilarityKind("Bad-name", _affine, "x", "X", "x"))
    with pytest.raises(RegistryError, match=r"^no thing 'c' is registered$"):
        reg.unregister("c")
    with pytest.raises(RegistryError, match=r"^unknown thing 'c' \(registered: a\)$"):
        reg["c"]


def test_a_block_that_fails_still_unregisters():
    with pytest.raises(RuntimeError):
        with KINDS.registered(TOY_KIND):
            raise RuntimeError("inside")
    assert KINDS.names() == ("posture", "motion")


# ---------------------------------------------------------------------- a toy similarity kind

def test_toy_kind_in_fields_config_and_help():
    with KINDS.registered(TOY_KIND):
        assert sweep.trial_fields() == ("distance", "similarity", "posture_similarity", "motion_similarity",
                                        "affine_similarity", "e_m", "e_l", "fell")
        assert sweep.metric_fields()[-8:-4] == ("trials_motion_upright", "trials_motion_upright_std",
                                                "trials_affine_upright", "trials_affine_upright_std")
        assert config.load(None, ["evaluation.similarity=affine"]).evaluation.similarity == "affine"
        assert config.registry_help()["evaluation.similarity"].endswith('or "affine" (2 x Eq. 2 - 1)')
    assert "affine_similarity" not in sweep.metric_fields()
    with pytest.raises(ConfigError, match=r"^evaluation.similarity: expected one of posture, motion, got 'affine'$"):
        config.load(None, ["evaluation.similarity=affine"])


@pytest.fixture(scope="module")
def toy_launch(tmp_path_factory):
    out = tmp_path_factory.mktemp("toy") / "run"
    with KINDS.registered(TOY_KIND):
        doc = train.train(QUICK, out, overrides=TINY + ["evaluation.similarity=affine"], log=lambda m: None)
        write_report(out, robustness=False)
    return doc, out


def test_toy_kind_runs_through_a_launch(toy_launch):
    doc, out = toy_launch
    per_run, final = doc["per_run"], doc["final"]["per_run"]
    assert "affine_similarity" in doc["fields"] and "trials_affine_upright_std" in doc["fields"]
    posture = np.asarray(per_run["posture_similarity"], float)
    np.testing.assert_allclose(per_run["affine_similarity"], 2 * posture - 1, atol=2e-6)
    np.testing.assert_allclose(per_run["similarity"], per_run["affine_similarity"], atol=0)
    np.testing.assert_allclose(final["affine_similarity"], 2 * np.asarray(final["posture_similarity"]) - 1,
                               atol=2e-6)
    report = (out / "report.md").read_text()
    assert "| S_m (affine, used) | S posture | S motion |" in report
    assert "S posture | S motion | S affine (used) |" in report
    assert "configured kind (affine, 2 S - 1)" in report


def test_report_of_a_toy_run_leaves_out_the_unregistered_kind(toy_launch):
    from mjx_imitation.report import analyse
    from mjx_imitation.report.markdown import _end_table

    doc, out = toy_launch
    head = _end_table(analyse(out))[0]
    assert head.endswith("| S_m (affine, used) | S posture | S motion |"), head


# ------------------------------------------------------------------------------ a toy step rule

def _half_step(*, eta, significance_z):
    del significance_z
    import optax

    return optax.chain(step_rules.sign(), optax.scale(0.5 * eta))


def test_toy_step_rule_steps_and_is_accepted_by_the_config():
    rule = step_rules.StepRule("half", _half_step, "Eq. 10 with half the step")
    signs = jnp.array([[1, -1], [0, 1], [-1, 0]], jnp.int8)
    scores = jnp.array([3.0, 2.0, 1.0])  # A+ beats A0 and A- for parameter 0; A- wins parameter 1
    params = pg.KohlStoneParams(epsilon=jnp.float32(0.1), eta=jnp.float32(0.2),
                                lower=jnp.full(2, -1.0), upper=jnp.full(2, 1.0))
    with step_rules.RULES.registered(rule):
        state, info = pg.tell(pg.init(jnp.zeros(2)), signs, scores, params, "half")
        np.testing.assert_allclose(info.step, [0.1, -0.1], atol=1e-7)
        assert config.load(None, ["learning.step_rule=half"]).learning.step_rule == "half"
        assert config.registry_help()["learning.step_rule"].endswith('or "half" (Eq. 10 with half the step)')
    with pytest.raises(ConfigError, match=r"^learning.step_rule: expected one of 'paper', 'kohl_stone', "
                                          r"'significant', got 'half'$"):
        config.load(None, ["learning.step_rule=half"])


# ------------------------------------------------------------------------------ a toy motion

# Both arms raised forward by 60 deg and lowered again (2.5 s), the legs in the stance.
REACH_FILE = """name: reach
loop: false
velocity_rule: neighbours
joints: [left_hip_pitch, left_knee_pitch, left_ankle_pitch, right_hip_pitch, right_knee_pitch, right_ankle_pitch,
         left_shoulder_pitch, right_shoulder_pitch, left_shoulder_roll, right_shoulder_roll]
viapoints:
  - {time: 0.0, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 0.0, 0.0, 8.0, 8.0]}
  - {time: 1.25, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 60.0, 60.0, 8.0, 8.0]}
  - {time: 2.5, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 0.0, 0.0, 8.0, 8.0]}
"""


def _reach_pose(seg, tau, phase, blend_s):
    """Both shoulders flex to ``height_deg`` and back, linearly, over the segment after its
    blend-in (a triangle in time)."""
    pose = dm.stand_pose(len(tau))
    u = np.clip((tau - blend_s) / max(seg.duration - blend_s, 1e-6), 0.0, 1.0)
    profile = 2.0 * np.minimum(u, 1.0 - u)
    for side in ("l", "r"):
        pose[f"sh_flex_{side}"] = pose[f"sh_flex_{side}"] + np.radians(seg.param("height_deg")) * profile
    return pose


def _reach(tmp_path):
    path = tmp_path / "reach.yaml"
    path.write_text(REACH_FILE)
    return dm.Motion("reach", _reach_pose, params={"height_deg": 57.0}, sway_weight=0.5, viapoints=path)


def test_toy_motion_in_the_names_the_scripts_and_the_repertoire(tmp_path):
    with motions.MOTIONS.registered(_reach(tmp_path)):
        assert playback.motion_names()[-1] == "reach"
        assert playback.repertoire_names()[5:] == ["reach", "wave_left_sweep", "wave_right_sweep"]
        assert playback.motion_path("reach") == tmp_path / "reach.yaml"
        seg = dm.Segment("reach", 3.0, params={"height_deg": 80.0})
        assert not seg.periodic and seg.param("height_deg") == 80.0
    assert "reach" not in playback.repertoire_names()
    with pytest.raises(ValueError, match=r"^unknown motion 'reach'; expected one of \('stand', 'walk', 'bow', "
                                         r"'wave_right', 'wave_left'\)$"):
        dm.Segment("reach", 3.0)


def test_toy_motion_is_performed_and_recognised(tmp_path):
    with motions.MOTIONS.registered(_reach(tmp_path)):
        demo = dm.demonstrate([dm.Segment("stand", 2.0), dm.Segment("reach", 3.0), dm.Segment("stand", 2.0)],
                              seed=1)
        rep = sg.build_repertoire()
        res = sg.segment_recording(demo_recording(demo), rep)
    assert "reach" in rep.names
    truth = demo.label == "reach"
    assert truth.sum() > 50
    assert np.mean(res.label[truth] == "reach") >= 0.8, np.unique(res.label[truth], return_counts=True)
    assert np.mean(res.label[~truth] == "reach") <= 0.15
    assert "reach" in [s.motion for s in res.segments]
