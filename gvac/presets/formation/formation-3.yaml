# The leader flies the figure eight (2 m/s peak, 2 m up); two followers in echelon to its right
# (east), in its frame (turned by its yaw). Vehicle k is spawned 2·k m east of the leader, so
# each follower's way to its place crosses nobody's. Closest pair: the two followers, 1.5 m
# apart (min over the leader's yaw; 2.12 m and 3.35 m from the leader).
leader: {scenario: figure8}
min_separation_m: 1.0
leader_timeout_s: 0.5
followers:
  - {offset_m: [-1.5, 1.5, 0.0], frame: leader}
  - {offset_m: [-1.5, 3.0, 0.0], frame: leader}
