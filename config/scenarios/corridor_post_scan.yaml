# Seen only by a laser: a 2.4 m corridor (x = 4 to 12 m) around the pair, then a post
# on the robot's path at x = 17 m. The sim publishes a LaserScan and no obstacle centres;
# the controller needs scan_topic: scan (the graph test sets it).
name: corridor_post_scan
duration: 26.0
side: left
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
walls: [[4.0, 1.7, 12.0, 1.7], [4.0, -0.7, 12.0, -0.7]]
obstacles: [[17.0, 1.0, 0.3]]
sensing: {obstacles: scan, scan: {range_max: 8.0, angle_increment: 0.0087, noise: 0.01, rate: 10.0}}
