# A real pedestrian (UCY Zara01 track 90, Lerner et al. 2007) and everyone who walked
# past them, replayed. The data file is not shipped: `accompany bench suite --data DIR`
# reads crowds_zara01.txt from DIR (the scenario is skipped when it is absent).
name: ucy_crowd
duration: 25.0
side: left
person: {model: track, file: crowds_zara01.txt, track_id: 90, origin: [0.0, 0.0]}
robot: {start_relative: [0.0, 1.0, 0.0]}
pedestrians: [{file: crowds_zara01.txt, ids: all}]
