# L1: L1-1-vis, one visible object
level: L1
episodes: ${profile.episodes.L1}
alpha: 1.0e-2  # weight of the REINFORCE loss
beta: 1.0  # weight of the baseline loss
