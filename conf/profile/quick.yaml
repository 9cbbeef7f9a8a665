# The CPU reproduction: 128 px frames and the project's own pretrained backbone (weights/*.json
# says how it was made); the episode counts are provisional until the performance issue tunes them.
name: quick
resolution: 128
input_size: 128
perception_weights: weights/backbone_seg128.pt
lr: 3.0e-4
episodes: {L1: 20000, L2: 20000, L3: 20000, L4: 20000}
parallel_episodes: 32
episodes_per_update: 32
log_every: 1024
checkpoint_every: 4096
keep_checkpoints: 2
test_episodes: 2000
replay_capacity: 1024
replay_updates: 4  # prediction-only updates on replayed episodes per fresh update
entropy: 0.0  # entropy bonus of the move policy, relative to REINFORCE (the paper: none)
actor_lr: null  # the move policy's learning rate (null: lr, as in the paper)
fresh_actor_stages: []  # stages whose move policy is re-initialised first (the paper: none)
