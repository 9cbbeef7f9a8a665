# L3: L3-2-occ, the smaller of two objects occluded
level: L3
episodes: ${profile.episodes.L3}
alpha: 1.0e-2  # weight of the REINFORCE loss
beta: 1.0  # weight of the baseline loss
rehearse: null  # a level whose scenes are mixed in, for part of the episodes (L5, L6: L4)
rehearse_share: 0.0
