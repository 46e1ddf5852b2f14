# Stand: the robot's rest stance, knees slightly bent (hip 20, knee 40, ankle 20 keeps the soles flat
# with the hip 0.122 m above the ankles), arms hanging slightly away from the body.
name: stand
loop: false
velocity_rule: zero
joints: [left_hip_pitch, left_knee_pitch, left_ankle_pitch, right_hip_pitch, right_knee_pitch, right_ankle_pitch,
         left_shoulder_roll, right_shoulder_roll]
viapoints:
  - {time: 0.0, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 8.0]}
  - {time: 1.0, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 8.0]}
