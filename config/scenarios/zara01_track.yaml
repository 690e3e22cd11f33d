# A real pedestrian from UCY Zara01 (Lerner et al. 2007, "Crowds by Example"; free for use
# with credit; file from StanfordASL/Trajectron-plus-plus), replayed at 2.5 Hz -> sim
# rate, shifted to start at the origin. The track ships with this file (data/, pedestrian
# 90 only, with its credit); another track: copy this file and point `file` at it.
name: zara01_track
duration: 60.0
side: left
person: {model: track, file: data/zara01_track90.txt, track_id: 90, origin: [0.0, 0.0]}
robot: {start_relative: [0.0, 1.0, 0.0]}
obstacles: []
