# circle_left six times, then stop
name: exhaustive
l4_episodes: ${profile.baseline_episodes}  # trained on L4 only, from a Model_L1
