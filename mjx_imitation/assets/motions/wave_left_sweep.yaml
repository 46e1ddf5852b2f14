# Wave the left hand by sweeping the arm side to side in front of the body, the "horizontal arm
# wave" of MSR Action3D (a02): a second style of the wave_left motion (the `motion` key), a
# separate module of the repertoire. The upper arm points forward, 25 deg below horizontal
# (shoulder pitch 65 deg). Shoulder roll, whose axis the pitch has tilted toward vertical, sweeps
# it from 45 deg out to the side (roll 45) to straight ahead (roll -10, the joint's limit). The
# elbow (axis parallel to the roll axis) carries the forearm on across the body at the inner end
# (elbow 40 deg), as people do. This is a loopable cycle of 1.2 s; the legs keep the stance.
name: wave_left_sweep
motion: wave_left
loop: true
period: 1.2
velocity_rule: neighbours
joints: [left_hip_pitch, left_knee_pitch, left_ankle_pitch, right_hip_pitch, right_knee_pitch, right_ankle_pitch,
         right_shoulder_roll, left_shoulder_pitch, left_shoulder_roll, left_elbow]
viapoints:
  - {time: 0.0, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 65.0, 45.0, 0.0]}
  - {time: 0.3, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 65.0, 18.0, 20.0]}
  - {time: 0.6, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 65.0, -10.0, 40.0]}
  - {time: 0.9, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 65.0, 18.0, 20.0]}
