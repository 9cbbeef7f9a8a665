# ground truth moves; evaluation only (an upper bound), never trained on
name: oracle
l4_episodes: null  # profile.episodes.L4
