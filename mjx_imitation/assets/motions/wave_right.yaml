# Wave the right hand the way people wave "hello": the right upper arm is held out to the side,
# about horizontal, and the forearm points up and swings side to side in the frontal plane.
# How the arm's joints give this pose: shoulder pitch 180 deg turns the arm's frame half a turn,
# so shoulder roll, counted from straight up in that frame, holds the upper arm out to the side at
# 75 deg (the servo holds it about 7 deg above horizontal against gravity). The elbow's axis is
# parallel to the roll axis, so elbow flexion 50..130 deg swings the forearm 40 deg to either side
# of vertical. Human waves recorded by Kinect and optical mocap (MSR Action3D a01, Bandai Namco
# wave-*-hand) hold the forearm up, and its side-to-side swing is their largest link motion; the
# earlier robot wave (upper arm 45 deg up, forearm swinging up and down around horizontal)
# matched none of them. wave_right_sweep is the other style of this motion. A loopable cycle
# of 0.8 s; the legs keep the stance.
name: wave_right
loop: true
period: 0.8
velocity_rule: neighbours
joints: [left_hip_pitch, left_knee_pitch, left_ankle_pitch, right_hip_pitch, right_knee_pitch, right_ankle_pitch,
         left_shoulder_roll, right_shoulder_pitch, right_shoulder_roll, right_elbow]
viapoints:
  - {time: 0.0, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 180.0, 75.0, 50.0]}
  - {time: 0.2, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 180.0, 75.0, 90.0]}
  - {time: 0.4, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 180.0, 75.0, 130.0]}
  - {time: 0.6, angles: [20.2, 40.4, 20.2, 20.2, 40.4, 20.2, 8.0, 180.0, 75.0, 90.0]}
