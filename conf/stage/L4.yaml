# L4: L4-overall, the three scene kinds 1/3 each
level: L4
episodes: ${roep.either:${policy.l4_episodes},${profile.episodes.L4}}  # the baselines': profile.baseline_episodes
alpha: 1.0e-4  # smaller for a stabler last stage (paper IV-C)
beta: 1.0
rehearse: null  # a level whose scenes are mixed in, for part of the episodes (L5, L6: L4)
rehearse_share: 0.0
