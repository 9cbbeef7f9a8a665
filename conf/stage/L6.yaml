# L6: L6-4-obj, three or four objects: L5's kinds, and four in view, one or two hidden (beyond the paper; roep.scenes.layouts)
level: L6
episodes: ${profile.episodes.L6}
alpha: 1.0e-4  # weight of the REINFORCE loss, as in L4
beta: 1.0  # weight of the baseline loss
rehearse: L4  # a quarter of the episodes are L4's scenes, so that what L4 taught stays (BENCHMARKS.md, the harder world)
rehearse_share: 0.25
