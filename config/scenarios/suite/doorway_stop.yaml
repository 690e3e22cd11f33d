# The person stops in a 0.9 m doorway for 4 s, then walks on.
name: doorway_stop
duration: 29.0
side: left
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0], stop: {at: 10.0, hold: 4.0}}
robot: {start: [0.0, 1.0, 0.0]}
walls: [[10.0, 0.45, 10.0, 6.0], [10.0, -0.45, 10.0, -6.0]]
