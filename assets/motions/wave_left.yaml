# Wave the left hand: the left upper arm is raised sideways and up (shoulder roll 135 deg, 45 deg
# above horizontal) and the elbow (which bends in the frontal plane, toward the midline) swings the
# forearm up and down around horizontal: elbow 15..75 deg puts the forearm 30 deg above to 30 deg
# below horizontal, pointing away from the body. A loopable cycle of 0.8 s; the legs keep the stance.
name: wave_left
loop: true
period: 0.8
velocity_rule: neighbours
joints: [left_hip_pitch, left_knee_pitch, left_ankle_pitch, right_hip_pitch, right_knee_pitch, right_ankle_pitch,
         right_shoulder_roll, left_shoulder_pitch, left_shoulder_roll, left_elbow]
viapoints:
  - {time: 0.0, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 0.0, 135.0, 15.0]}
  - {time: 0.2, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 0.0, 135.0, 45.0]}
  - {time: 0.4, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 0.0, 135.0, 75.0]}
  - {time: 0.6, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 0.0, 135.0, 45.0]}
