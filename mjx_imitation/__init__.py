"""mjx_imitation: imitation learning of humanoid walking from KINECT-style demonstrations.

Reproduces Takahashi et al., "Motion Segmentation and Recognition for Imitation Learning and
Influence of Bias for Learning Walking Motion of Humanoid Robot Based on Human Demonstrated
Motion", JACIII 19(4), 2015, with MuJoCo MJX rollouts batched by ``jax.vmap``.

The modules follow the data flow: mocap -> skeleton (link postures, Eq. 1) -> similarity
(Eqs. 2-4) -> segmentation -> viapoints (Eqs. 5-7) -> rollout -> evaluation -> policy
gradient (Eqs. 8-10) -> sweep -> checkpoint/export/viz.
"""

__version__ = "0.1.0"
