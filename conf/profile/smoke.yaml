# Seconds per stage: for tests and for trying the pipeline.
name: smoke
resolution: 32
framing: square
input_size: 32
perception_weights: random
fusion: detect
move_input: memory  # what the move policy and its baseline read: memory (m_t, the paper's) | memory_visual (ours: m_t beside this view's v_t) | memory_visual_belief (ours: and the predictor's answer logits)
tally_excess: 0.0  # ours, with detect_tally only (0: none)
lr: 1.0e-3
episodes: {L1: 32, L2: 32, L3: 32, L4: 32}
baseline_episodes: 16  # the baselines' L4 (shorter than episodes.L4, so that the tests see it used)
parallel_episodes: 8
episodes_per_update: 16
log_every: 16
checkpoint_every: 16
keep_checkpoints: 2
test_episodes: 16
replay_capacity: 64
replay_updates: 1  # prediction-only updates on replayed episodes per fresh update
entropy: 0.0  # entropy bonus of the move policy, relative to REINFORCE (the paper: none)
advantage: baseline  # what REINFORCE scores a move against: baseline (the paper's b(m_t)) | stop (ours: the reward stopping there would have earned)
reward: paper  # the move policy's return: paper (+-1 for a right / wrong answer) | probability | clipped_linear (the predictor's probability of the right answer, above chance: IRRL, Li et al. 2023); each + 1/(T+2)
prediction_loss: final  # where the existence prediction is supervised: final (after the last view, the paper's) | every_step (after each view)
move_states: training  # what the move policy and its baseline learn on: training (the prediction's states, with the head's dropout: the paper's) | acting (ours: the states they acted on, no dropout)
learner: reinforce  # the learning rule (roep.learner.LEARNERS): reinforce = the paper's REINFORCE + cross-entropy, with the options above
actor_lr: null  # the move policy's learning rate (null: lr, as in the paper)
fresh_actor_stages: []  # stages whose move policy is re-initialised first (the paper: none)
actor_warmup: 0  # episodes of such a stage before its move policy learns (the paper: none)
explore: {L1: 0.0, L2: 0.0, L3: 0.0, L4: 0.0}  # stage -> share of episodes acted with random moves, for the prediction only (the paper: none)
teacher: {L1: 0, L2: 0, L3: 0, L4: 0}  # stage -> episodes at its start acted by the oracle, which the move policy imitates (ground truth in training; the paper: none)
teacher_seen_pixels: null  # pixels of a partly hidden object that the teacher and the imitation targets count as seeing it (null: evaluate.py's seen_pixels)
imitation: {L1: 0.0, L2: 0.0, L3: 0.0, L4: 0.0}  # stage -> weight of imitating the oracle's move at every state the policy's own episodes reach (the paper: none)
imitation_steps: 0  # extra steps of the imitation loss alone on each imitated batch (the move policy only; 0: none)
imitation_ties: right  # where both sides show the hiding place as soon, the imitation targets say: right (the oracle's circle_right) | split (half each)
reinforce_weight: {L1: 1.0, L2: 1.0, L3: 1.0, L4: 1.0}  # stage -> weight of the move policy's REINFORCE term after its warm-up (the paper: 1; 0 with imitation: it imitates the oracle alone, DAgger)
greedy_moves: argmax  # how the learned move policy acts in evaluation: argmax (the paper's) | move_or_stop (ours: stop unless both moves together are likelier)
stop_when_sure: 1.0  # acting greedily, stop where the predictor is surer of its answer than this: 1.0 never (the paper's)
stop_when_sure_from: 0  # that gate from the view after this many moves on (0: every view)
stop_when_named: 20.0  # with detect_tally, stop where more other objects than this are named and the predictor answers no: 20.0 never (the paper's)
