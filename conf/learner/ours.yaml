# The quick reproduction's rule: the paper's REINFORCE + cross-entropy, with replayed prediction
# updates, random-move exploration and an oracle teacher in L3 and L4. BENCHMARKS.md, "Learning".
name: reinforce  # the learning rule (roep.learner.LEARNERS)
actor_lr: 5.0e-3  # the move policy's and its baseline's learning rate; null: profile.lr
entropy: 0.0  # entropy bonus of the move policy, relative to REINFORCE
reward: paper  # the move policy's return: paper (+-1 right / wrong) | probability | clipped_linear (IRRL), each + 1/(T+2)
prediction_loss: final  # where the prediction is supervised: final (after the last view) | every_step
replay_updates: 4  # prediction-only updates on replayed episodes after each fresh update
replay_capacity: 1024  # episodes the replay keeps
fresh_actor_stages: [L3]  # stages whose move policy and baseline are re-initialised first
actor_warmup: 0.3333333333333333  # share of such a stage's episodes (here a third) before its move policy learns
explore: {L1: 0.0, L2: 0.0, L3: 0.5, L4: 0.25, L5: 0.25, L6: 0.25}  # stage -> share of episodes acted with random moves, which train the prediction only
teacher: {L1: 1.0, L2: 1.0, L3: 0.3333333333333333, L4: 0.0, L5: 0.0, L6: 0.0}  # stage -> share of its episodes, at its start, acted by the oracle (ground truth), which the move policy imitates
imitation: {L1: 0.0, L2: 0.0, L3: 1.0, L4: 1.0, L5: 1.0, L6: 1.0}  # stage -> weight of imitating the oracle's move at every state the policy's own episodes reach
