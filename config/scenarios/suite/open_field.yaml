# Open field: a straight 20 m walk, nothing in the way (the paper's controller, unchanged).
name: open_field
duration: 25.0
side: left
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
