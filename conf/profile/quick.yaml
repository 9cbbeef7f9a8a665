# The CPU reproduction, 10 to 30 minutes per curriculum here: 160 x 96 frames framed to the table,
# the project's own pretrained backbone, and our perception, learning rule and acting.
# BENCHMARKS.md says what each of them buys.
defaults:
  - /perception@_global_.perception: ours
  - /learner@_global_.learner: ours
  - /acting@_global_.acting: ours

name: quick
resolution: 160  # frame width in pixels
framing: table  # only the band of rows that holds the table (roep.scenes.geometry): 160 x 96 px
input_size: 160  # the width the backbone reads
# pretrained here on table frames (python -m roep.pretrain; weights/backbone_mixed_table160_long_cls.json says how)
backbone: weights/backbone_mixed_table160_long_cls.pt
backbone_random_looks: weights/backbone_mixed_table160_long_random.pt  # the backbone of the runs in random looks (Table VI's ours_random): pretrained in random looks
lr: 1.0e-3  # Adam's learning rate (learner.actor_lr may set the move policy's apart)
episodes: {L1: 4096, L2: 4096, L3: 6144, L4: 12288, L5: 6144, L6: 3072}  # training episodes per stage (L6: half of L5, BENCHMARKS.md the harder world)
baseline_episodes: 6144  # the fixed-move baselines' L4 (no move policy to learn)
parallel_episodes: 32  # episodes rendered side by side
episodes_per_update: 32  # fresh episodes per update
log_every: 1024  # episodes between logged scalars
checkpoint_every: 2048  # episodes between checkpoints
keep_checkpoints: 2  # checkpoints kept per stage
test_episodes: 2000  # episodes per test set
