# The paper's learning rule: REINFORCE against a learned baseline plus the prediction's
# cross-entropy, on fresh on-policy episodes only, one learning rate for every part.
name: reinforce  # the learning rule (roep.learner.LEARNERS)
actor_lr: null  # the move policy's and its baseline's learning rate; null: profile.lr
entropy: 0.0  # entropy bonus of the move policy, relative to REINFORCE
reward: paper  # the move policy's return: paper (+-1 right / wrong) | probability | clipped_linear (IRRL), each + 1/(T+2)
prediction_loss: final  # where the prediction is supervised: final (after the last view) | every_step
replay_updates: 0  # prediction-only updates on replayed episodes after each fresh update
replay_capacity: 1024  # episodes the replay keeps
fresh_actor_stages: []  # stages whose move policy and baseline are re-initialised first
actor_warmup: 0.0  # share of such a stage's episodes before its move policy learns
explore: {L1: 0.0, L2: 0.0, L3: 0.0, L4: 0.0, L5: 0.0, L6: 0.0}  # stage -> share of episodes acted with random moves, which train the prediction only
teacher: {L1: 0.0, L2: 0.0, L3: 0.0, L4: 0.0, L5: 0.0, L6: 0.0}  # stage -> share of its episodes, at its start, acted by the oracle (ground truth), which the move policy imitates
imitation: {L1: 0.0, L2: 0.0, L3: 0.0, L4: 0.0, L5: 0.0, L6: 0.0}  # stage -> weight of imitating the oracle's move at every state the policy's own episodes reach
