# the learned actor: sampled in training, argmax in evaluation
name: learned
l4_episodes: null  # profile.episodes.L4
