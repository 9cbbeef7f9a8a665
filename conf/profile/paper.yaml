# The paper's protocol: 256 px frames resized to 224, ImageNet backbone, Adam 1e-4,
# 900k / 900k / 400k / 400k training episodes and 10k test episodes per test set.
defaults:
  - /perception@_global_.perception: paper
  - /learner@_global_.learner: paper
  - /acting@_global_.acting: paper

name: paper
resolution: 256  # frame width in pixels
framing: square  # the whole 58-degree view (the paper does not record its camera)
input_size: 224  # the width the backbone reads
backbone: auto  # auto (ImageNet when it can be had, else a fixed random backbone) | imagenet | random | PATH
backbone_random_looks: null  # the backbone of the runs in random looks (Table VI's ours_random); null: backbone
lr: 1.0e-4  # Adam's learning rate
episodes: {L1: 900000, L2: 900000, L3: 400000, L4: 400000, L5: 400000, L6: 400000}  # training episodes per stage
baseline_episodes: null  # the fixed-move baselines' L4; null: episodes.L4
parallel_episodes: 32  # episodes rendered side by side
episodes_per_update: 32  # fresh episodes per update
log_every: 10000  # episodes between logged scalars
checkpoint_every: 50000  # episodes between checkpoints
keep_checkpoints: 3  # checkpoints kept per stage
test_episodes: 10000  # episodes per test set
