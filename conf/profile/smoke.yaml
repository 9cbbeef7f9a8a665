# Seconds per stage: for tests and for trying the pipeline. Tiny frames, our methods, the quick
# profile's backbone (its convolutions and classifier read frames of any size).
defaults:
  - /perception@_global_.perception: ours
  - /learner@_global_.learner: ours
  - /acting@_global_.acting: ours

name: smoke
resolution: 32  # frame width in pixels
framing: square  # the whole view
input_size: 32  # the width the backbone reads
backbone: weights/backbone_mixed_table160_long_cls.pt
backbone_random_looks: weights/backbone_mixed_table160_long_random.pt  # the backbone of the runs in random looks (Table VI's ours_random): pretrained in random looks
lr: 1.0e-3  # Adam's learning rate
episodes: {L1: 32, L2: 32, L3: 32, L4: 32, L5: 32, L6: 32}  # training episodes per stage
baseline_episodes: 16  # the baselines' L4, shorter than episodes.L4 so that the tests see it used
parallel_episodes: 8  # episodes rendered side by side
episodes_per_update: 16  # fresh episodes per update
log_every: 16  # episodes between logged scalars
checkpoint_every: 16  # episodes between checkpoints
keep_checkpoints: 2  # checkpoints kept per stage
test_episodes: 16  # episodes per test set
