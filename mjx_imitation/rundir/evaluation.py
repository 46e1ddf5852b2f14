"""What the report shows of a finished run beyond its learning, computed once and stored in it.

:func:`evaluate` simulates what the report may not (the report only reads): every run's final
walk replayed over the robustness set, unless training already stored that replay in
metrics.json (``evaluate_robustness: true``, the default), and, for a run with the conventional
baseline, the highest posture S_m the robot's body can reach against the run's demonstration
(:mod:`mjx_imitation.imitation_bound`) beside the stock walk's. Both go to DIR/evaluation.json
(:meth:`mjx_imitation.rundir.RunDir.write_evaluation`), which ``report`` reads.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from mjx_imitation import rundir


class NotFinishedError(rundir.RunDirError):
    """The run has no final walk to evaluate yet."""


def reachable(setup, demo) -> dict:
    """{"posture": the highest posture S_m any pose of the learned joints reaches against the
    demonstration's cycle, "stock_posture": the stock walk's S_m}."""
    from mjx_imitation import demonstration, imitation_bound, robot

    joints = [robot.JOINT_NAMES[j] for j in sorted(set(int(j) for j in setup.layout.joint_index))]
    bound = imitation_bound.reachable_similarity(demo.cycle, joints, setup.cfg.physics)
    stock = demonstration.stock_similarity(demo, setup.walk, setup.cfg.physics)
    return {"posture": float(bound.posture), "stock_posture": float(stock)}


def evaluate(run_dir, *, log: Callable[[str], None] = print) -> dict:
    """Compute and store DIR/evaluation.json for a finished run; returns it.

    Raises:
      NotFinishedError: the run's latest intact checkpoint is not its final one.
      rundir.RunDirError: the run directory is missing or malformed (the message names the file).
    """
    from mjx_imitation import robustness

    rd = rundir.RunDir(run_dir)
    doc = rd.read_metrics()
    if doc.get("final") is None:
        raise NotFinishedError(rd.metrics_path, f"the run has no final trial yet ({doc.get('completed_updates')} "
                                                f"of {doc.get('num_updates')} learning updates)")
    run = rundir.restore(rd.path)
    if run.learning_update != int(doc["num_updates"]):
        raise NotFinishedError(rd.checkpoint_dir, f"the latest intact checkpoint is learning update "
                                                  f"{run.learning_update}, not the final {doc['num_updates']}")
    out = {}
    if doc.get("robustness"):
        log("robustness: stored by training, kept in metrics.json")
    else:
        out["robustness"] = robustness.run_replays(run.setup, np.asarray(run.state["theta"]))
        log(f"robustness: every run's final walk over {out['robustness']['conditions']} conditions")
    if any(r.get("baseline") for r in doc["runs"]):
        try:
            demo = rd.load_demonstration()
        except rundir.RunDirError as err:
            out["reachable"] = {"message": f"not computed: {err}"}
            log(f"reachable posture S_m: {out['reachable']['message']}")
        else:
            out["reachable"] = reachable(run.setup, demo)
            log(f"reachable posture S_m {out['reachable']['posture']:.4f} "
                f"(stock walk {out['reachable']['stock_posture']:.4f})")
    rd.write_evaluation(out)
    return out
