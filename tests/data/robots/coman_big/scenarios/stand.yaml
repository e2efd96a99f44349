# Standing 10 s on flat ground.
name: coman_big_stand
robot: ../robot.yaml
duration_s: 10.0
seed: 3
terrain: {type: flat, friction: 0.8}
