"""mjx_imitation: imitation learning of humanoid walking from KINECT-style demonstrations.

Reproduces Takahashi et al., "Motion Segmentation and Recognition for Imitation Learning and
Influence of Bias for Learning Walking Motion of Humanoid Robot Based on Human Demonstrated
Motion", JACIII 19(4), 2015, with MuJoCo MJX rollouts batched by ``jax.vmap``.

The modules follow the data flow: mocap -> skeleton (link postures, Eq. 1) -> similarity
(Eqs. 2-4) -> segmentation -> viapoints (Eqs. 5-7) -> rollout -> evaluation -> policy
gradient (Eqs. 8-10) -> sweep -> checkpoint/export/viz.
"""

import os as _os

__version__ = "0.1.0"

# XLA:CPU's multithreaded Eigen pool can wedge for good when executing large vmapped MJX programs
# (seen here: a batch of 64 rollouts hangs in block_until_ready on 2 cores, every thread parked;
# the same is reported upstream for other vmap-heavy JAX programs). Single-threaded Eigen avoids
# it at a small cost on CPU and does not touch GPU kernels. XLA reads the flag when the backend
# starts, so it is set here, before anything has run; a user's own setting wins.
if "--xla_cpu_multi_thread_eigen" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()
