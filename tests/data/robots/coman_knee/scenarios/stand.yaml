# Standing 5 s on flat ground.
name: coman_knee_stand
robot: ../robot.yaml
duration_s: 5.0
seed: 3
terrain: {type: flat, friction: 0.8}
