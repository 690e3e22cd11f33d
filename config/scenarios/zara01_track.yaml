# A real pedestrian from UCY Zara01 (Lerner et al. 2007; file from
# StanfordASL/Trajectron-plus-plus), replayed at 2.5 Hz -> sim rate, shifted to start at
# the origin. The file is read from the shared data folder, not copied into this repo.
name: zara01_track
duration: 60.0
side: left
person: {model: track, file: ../../../shared/data/pedestrians/crowds_zara01.txt, track_id: 90, origin: [0.0, 0.0]}
robot: {start_relative: [0.0, 1.0, 0.0]}
obstacles: []
