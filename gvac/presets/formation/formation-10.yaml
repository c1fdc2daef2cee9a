# The leader flies the figure eight; 9 followers abreast of it to its right (east), 1.5 m
# apart, in its frame. Vehicle k is spawned 2·k m east of the leader: each moves 0.5·k m west
# to its place, in order, crossing nobody. Closest pairs 1.5 m (min_separation_m 1.0).
leader: {scenario: figure8}
min_separation_m: 1.0
leader_timeout_s: 0.5
followers:
  - {offset_m: [0.0, 1.5, 0.0], frame: leader}
  - {offset_m: [0.0, 3.0, 0.0], frame: leader}
  - {offset_m: [0.0, 4.5, 0.0], frame: leader}
  - {offset_m: [0.0, 6.0, 0.0], frame: leader}
  - {offset_m: [0.0, 7.5, 0.0], frame: leader}
  - {offset_m: [0.0, 9.0, 0.0], frame: leader}
  - {offset_m: [0.0, 10.5, 0.0], frame: leader}
  - {offset_m: [0.0, 12.0, 0.0], frame: leader}
  - {offset_m: [0.0, 13.5, 0.0], frame: leader}
