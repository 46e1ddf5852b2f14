# Servo map: how `mjx-imitation export` turns a joint angle of the model into the position the
# robot's servo is commanded to, in the servo's own units (mjx_imitation.export.load_servo_map).
#
#   units = center + units_per_deg * (direction * angle_deg + zero_offset_deg)
#
# rounded to the nearest integer (integer_units: true), and it must lie in [min, max] at every
# moment of the motion (the exporter refuses the motion otherwise and says where).
#
# Per joint (every joint of mjx_imitation.robot.JOINT_NAMES must be listed, no others):
#   id               the robot's servo id (an integer >= 0, unique)
#   direction        +1 or -1: whether the servo units grow with the model's joint angle
#   zero_offset_deg  the servo angle (degrees from its centre, in the servo's own sense) at which
#                    the joint reads 0: the trim of a real robot
#   units_per_deg    servo units per degree (> 0)
#   center           servo units at the servo's centre
#   min, max         the servo units the robot may be sent (min < max)
# Fields left out of a joint's entry come from `defaults:` (every field but id may go there).
#
# The default map below is for the project's robot model, assets/robot.xml (a Robovie-X-class
# 17-servo humanoid), with KRS/ICS-style hobby servos:
# - ids 0-16 in the model's actuator order (JOINT_NAMES, = the MJCF's actuator order);
# - positions 3500..11500 over 270 degrees of horn travel, 7500 = centre, hence
#   units_per_deg = 8000 / 270 = 29.6296... (0.03375 deg per unit) and +-135 deg of travel;
# - zero_offset_deg 0: the model's zero pose (legs straight, arms down) is every servo's centre;
# - direction = the sign of the joint's hinge axis in the MJCF (+1 for +x/+y/+z, -1 for
#   -x/-y/-z), so the units grow with a right-handed rotation about the body's positive axis for
#   every servo, as if each were mounted with its output shaft along that axis; mirrored
#   left/right joints therefore get opposite directions where the model mirrors their axes;
# - min/max = the joint's range in the model turned into units (rounded to the nearest unit, so
#   an angle inside the joint range never rounds outside [min, max]), cut to the servo's
#   3500..11500: the shoulders (range -180..180 and -10..180 deg) and the knees (up to 140 deg) are
#   limited to 135 deg from centre by the servo, not by the joint.
# Measure the trims, directions and limits on a real robot and pass your own map with
# `mjx-imitation export ... --servo-map MY_MAP.yaml`.
robot: mjx_imitation robot model (assets/robot.xml), KRS/ICS-style servos 3500..11500
units: servo position units (7500 = centre, 29.63 per degree)
integer_units: true
defaults: {center: 7500, units_per_deg: 29.62962962962963, zero_offset_deg: 0.0}
joints:
  head_yaw:             {id:  0, direction:  1, min:  4833, max: 10167}  # axis +z, range [-90, 90] deg
  left_shoulder_pitch:  {id:  1, direction: -1, min:  3500, max: 11500}  # axis -y, range [-180, 180] deg
  left_shoulder_roll:   {id:  2, direction:  1, min:  7204, max: 11500}  # axis +x, range [-10, 180] deg
  left_elbow:           {id:  3, direction: -1, min:  3500, max:  7648}  # axis -x, range [-5, 150] deg
  right_shoulder_pitch: {id:  4, direction: -1, min:  3500, max: 11500}  # axis -y, range [-180, 180] deg
  right_shoulder_roll:  {id:  5, direction: -1, min:  3500, max:  7796}  # axis -x, range [-10, 180] deg
  right_elbow:          {id:  6, direction:  1, min:  7352, max: 11500}  # axis +x, range [-5, 150] deg
  left_hip_roll:        {id:  7, direction:  1, min:  6611, max:  8833}  # axis +x, range [-30, 45] deg
  left_hip_pitch:       {id:  8, direction: -1, min:  4241, max:  9278}  # axis -y, range [-60, 110] deg
  left_knee_pitch:      {id:  9, direction:  1, min:  7352, max: 11500}  # axis +y, range [-5, 140] deg
  left_ankle_pitch:     {id: 10, direction: -1, min:  5426, max:  9574}  # axis -y, range [-70, 70] deg
  left_ankle_roll:      {id: 11, direction:  1, min:  6315, max:  8685}  # axis +x, range [-40, 40] deg
  right_hip_roll:       {id: 12, direction: -1, min:  6167, max:  8389}  # axis -x, range [-30, 45] deg
  right_hip_pitch:      {id: 13, direction: -1, min:  4241, max:  9278}  # axis -y, range [-60, 110] deg
  right_knee_pitch:     {id: 14, direction:  1, min:  7352, max: 11500}  # axis +y, range [-5, 140] deg
  right_ankle_pitch:    {id: 15, direction: -1, min:  5426, max:  9574}  # axis -y, range [-70, 70] deg
  right_ankle_roll:     {id: 16, direction: -1, min:  6315, max:  8685}  # axis -x, range [-40, 40] deg
