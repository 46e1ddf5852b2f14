"""A procedural human demonstrator: KINECT-like recordings with exact ground truth.

The paper's recordings (a person in front of a KINECT: stand, walk, bow, wave right hand, wave
left hand, and a walk whose speed changes, Fig. 9) are not available, so this package makes them:
a kinematic human of standard proportions whose 16 joints (:data:`skeleton.JOINT_NAMES`) are the
forward kinematics of a handful of joint angles, driven by procedural motions, blended smoothly
from one motion to the next, and optionally made sensor-like (Gaussian jitter, dropped frames,
KINECT camera coordinates). Every frame carries its ground truth: the motion's name, and for the
periodic motions (walk, wave) the cycle period and the phase within the cycle.

Numpy only, and deterministic given a seed. The motions are the records of the registry
:data:`MOTIONS` (:mod:`mjx_imitation.demonstrator.motions`); a user registers more.

Frames and conventions
----------------------
World (the default output): metres, z up, the floor at z = 0, origin on the floor under the
pelvis at the start. The body's own frame follows :mod:`skeleton` (x from HIP_LEFT to HIP_RIGHT,
y forward, z up); a body with heading 0 faces and walks along world +y, and a heading h (degrees)
turns it counter-clockwise about z, so it faces (-sin h, cos h, 0).

Camera (``frame="camera"``): KINECT v1 skeleton space, right-handed, metres: x to the sensor's
left, y up, z along the optical axis away from the sensor. The camera stands ``camera_distance_m``
in front of the start position (at world (0, d, camera_height_m)) looking back at it (along world
-y), pitched down by ``camera_tilt_deg``; a body at heading 0 faces the camera, as KINECT assumes.
Occlusion and the sensor's range are not modelled.

Joint angles (all in degrees in the tables below; radians inside)
-----------------------------------------------------------------
Every limb bone is a rotation of a unit vector, so bones are exactly rigid whatever the angles,
and blending two motions blends angles, never positions.

* legs: thigh = Rx(hip_flex) Ry(-s hip_abd) (0, 0, -1), shank = thigh rotation . Rx(-knee)
  (0, 0, -1), with s = -1 on the left and +1 on the right: hip flexion swings the thigh forward,
  abduction swings it outward, knee flexion swings the shank backward.
* trunk (HIP_CENTER -> SPINE -> SHOULDER_CENTER, rigid): Rz(trunk_yaw) Rx(-trunk_pitch)
  Ry(trunk_roll) on top of the pelvis yaw; trunk pitch > 0 bends forward (a bow). The head
  (SHOULDER_CENTER -> HEAD) has its own forward flexion on top of the trunk.
* arms, in the trunk frame: Rx(sh_flex) Ry(-s sh_abd) Rz(-s sh_rot) (0, 0, -1) for the upper arm
  (flexion forward, abduction outward, external rotation of the humerus), and that rotation .
  Rx(elbow) (0, 0, -1) for the forearm. With the arm abducted ~85 deg and externally rotated 90
  deg, elbow flexion moves the forearm side to side in the frontal plane: a wave.
* the pelvis height puts the lower ankle at the ankle height above the floor (so walking makes the
  pelvis rise and fall), and the pelvis moves forward at the blended walking speed.
* quiet-standing sway: the whole body turns rigidly about the point between the ankles by a small
  smooth random angle (a fraction of a degree, seeded).
"""

from mjx_imitation.demonstrator.body import Body, walk_stride_length
from mjx_imitation.demonstrator.files import labels_path, read_labels, write
from mjx_imitation.demonstrator.motions import ANGLES, MOTIONS, Motion, motion_names, periodic_motions, stand_pose
from mjx_imitation.demonstrator.perform import Demonstration, Options, camera_to_world, demonstrate
from mjx_imitation.demonstrator.script import Segment, SegmentSpan, default_script, speed_change_walk_script

__all__ = [
    "MOTIONS",
    "ANGLES",
    "Motion",
    "motion_names",
    "periodic_motions",
    "stand_pose",
    "Body",
    "Segment",
    "SegmentSpan",
    "Demonstration",
    "Options",
    "demonstrate",
    "default_script",
    "speed_change_walk_script",
    "write",
    "read_labels",
    "labels_path",
    "camera_to_world",
    "walk_stride_length",
]
