# Standing 3 s on flat ground: no daemon configuration or bus plan of its own (built-in daemon
# defaults, a bus plan generated for its 34 driven joints).
name: quirks_stand
robot: ../robot.yaml
duration_s: 3.0
seed: 5
terrain: {type: flat, friction: 0.8}
