# strider's own controller parameters (robot.yaml 'controller'): its legs have no hip yaw, so a
# stance sole cannot turn relative to the pelvis and the robot cannot turn on its feet (a yaw-rate
# command made it fall within 5 s); the daemon refuses any yaw-rate command. Gains: derived.
walk: {max_wz_rad_s: 0}
