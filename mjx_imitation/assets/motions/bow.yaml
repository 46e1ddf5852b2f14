# Bow: from the stance, bend forward at the hips (the knees give a little and the ankles push the
# hips back so the centre of mass stays over the soles), hold, and come back up. Not periodic.
name: bow
loop: false
velocity_rule: neighbours
joints: [left_hip_pitch, left_knee_pitch, left_ankle_pitch, right_hip_pitch, right_knee_pitch, right_ankle_pitch,
         left_shoulder_pitch, right_shoulder_pitch, left_shoulder_roll, right_shoulder_roll, head_yaw]
viapoints:
  - {time: 0.0, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 0.0, 0.0, 8.0, 8.0, 0.0]}
  - {time: 0.5, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 0.0, 0.0, 8.0, 8.0, 0.0]}
  - {time: 1.5, angles: [65.0, 40.0, 5.0, 65.0, 40.0, 5.0, 10.0, 10.0, 5.0, 5.0, 0.0]}
  - {time: 2.5, angles: [65.0, 40.0, 5.0, 65.0, 40.0, 5.0, 10.0, 10.0, 5.0, 5.0, 0.0]}
  - {time: 3.5, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 0.0, 0.0, 8.0, 8.0, 0.0]}
  - {time: 4.0, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 0.0, 0.0, 8.0, 8.0, 0.0]}
