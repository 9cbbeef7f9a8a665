# The CPU reproduction (10 to 30 minutes per curriculum here): 160 x 96 frames framed to the table,
# the project's own pretrained backbone (weights/*.json says how it was made), our query-conditioned
# detector head that also says where, what the backbone's own classifier names there and which objects
# it names anywhere in view, and a move policy that reads the view beside the memory, imitates the
# oracle in L3 and L4 (BENCHMARKS.md, sessions 10-12) and decides to look before deciding where
# (session 15); every change of the paper's protocol is a value here and is written to each results.json.
name: quick
resolution: 160  # frame width in pixels
# ours: only the band of rows that holds the table (roep.scenes.geometry): 160 x 96 px, 0.94 of a square
# 128 px frame's pixels, each object 1.25 times as large (square: the whole view, the paper's kind of frame)
framing: table
input_size: 160
# pretrained on table frames of single objects, same-category pairs and objects behind props, 16,000
# frames x 10 epochs at a cosine rate, its classifier saved with it (python -m roep.pretrain ... --framing
# table --scenes mixed --schedule cosine; weights/backbone_mixed_table160_long_cls.json; BENCHMARKS.md,
# sessions 9, 13 and 17)
perception_weights: weights/backbone_mixed_table160_long_cls.pt
# ours: query-conditioned linear detectors, max-pooled, where each peaks in the view, the frozen
# pretraining classifier's score for the asked object there, and its highest score for each catalogue
# object anywhere in view (roep.modules.perception; BENCHMARKS.md, sessions 16-20), and how many other
# objects those name: the predictor alone reads the highest such count so far, the move policy reads
# what detect_inventory gives it (session 26)
fusion: detect_tally
move_input: memory_visual  # what the move policy and its baseline read: memory (m_t, the paper's) | memory_visual (ours: m_t beside this view's v_t) | memory_visual_belief (ours: and the predictor's answer logits)
tally_excess: 0.0  # with detect_tally, the predictor also reads how far the count goes beyond one other object, times this (0: not at all; ours; BENCHMARKS.md, sessions 31-32)
lr: 1.0e-3
episodes: {L1: 4096, L2: 4096, L3: 6144, L4: 12288}  # L4 twice L3's: the move policy goes on learning there (session 26)
baseline_episodes: 6144  # ours: the baselines' L4 as long as L3, as the paper's L4 is; only our move policy needs the longer L4 (session 31)
parallel_episodes: 32
episodes_per_update: 32
log_every: 1024
checkpoint_every: 2048
keep_checkpoints: 2
test_episodes: 2000
replay_capacity: 1024
replay_updates: 4  # prediction-only updates on replayed episodes per fresh update
entropy: 0.0  # entropy bonus of the move policy, relative to REINFORCE (the paper: none)
advantage: baseline  # what REINFORCE scores a move against: baseline (the paper's b(m_t)) | stop (ours: the reward stopping there would have earned)
reward: paper  # the move policy's return: paper (+-1 for a right / wrong answer) | probability | clipped_linear (the predictor's probability of the right answer, above chance: IRRL, Li et al. 2023); each + 1/(T+2)
prediction_loss: final  # where the existence prediction is supervised: final (after the last view, the paper's) | every_step (after each view)
move_states: training  # what the move policy and its baseline learn on: training (the prediction's states, with the head's dropout: the paper's) | acting (ours: the states they acted on, no dropout)
learner: reinforce  # the learning rule (roep.learner.LEARNERS): reinforce = the paper's REINFORCE + cross-entropy, with the options above
actor_lr: 5.0e-3  # the move policy's and its baseline's learning rate (null: lr, as in the paper)
fresh_actor_stages: [L3]  # stages whose move policy is re-initialised first (the paper: none)
actor_warmup: 2048  # episodes of such a stage before its move policy learns (the paper: none)
explore: {L1: 0.0, L2: 0.0, L3: 0.5, L4: 0.25}  # stage -> share of episodes acted with random moves, for the prediction only (the paper: none)
# stage -> episodes at its start acted by the oracle, which the move policy imitates (ground truth in
# training; the paper: none). All of L1 and L2, where everything is in view and the oracle stops at
# once: with detect_named the move policy learnt there to always move six times (BENCHMARKS.md, session 18)
teacher: {L1: 4096, L2: 4096, L3: 2048, L4: 0}
teacher_seen_pixels: null  # pixels of a partly hidden object that the teacher and the imitation targets count as seeing it (null: evaluate.py's seen_pixels)
imitation: {L1: 0.0, L2: 0.0, L3: 1.0, L4: 1.0}  # stage -> weight of imitating the oracle's move at every state the policy's own episodes reach (the paper: none)
imitation_steps: 0  # extra steps of the imitation loss alone on each imitated batch (the move policy only; 0: none)
imitation_ties: right  # where both sides show the hiding place as soon, the imitation targets say: right (the oracle's circle_right) | split (half each)
reinforce_weight: {L1: 1.0, L2: 1.0, L3: 1.0, L4: 1.0}  # stage -> weight of the move policy's REINFORCE term after its warm-up (the paper: 1; 0 with imitation: it imitates the oracle alone, DAgger)
# ours: stop unless both moves together are likelier than stopping, then the likelier side; argmax stops
# where the wish to move is split between the sides (BENCHMARKS.md, session 15). Changes no training
greedy_moves: move_or_stop  # how the learned move policy acts in evaluation: argmax (the paper's) | move_or_stop
# ours: acting greedily, stop where the predictor is surer of its answer than this (1.0: never, the
# paper's); on the reproduction's final models 0.99 cut a third of L4's moves at no accuracy (BENCHMARKS.md,
# session 20); chosen on the validation sets by a rule fixed beforehand (session 23): 0.98 then, 0.99 for
# detect_tally with the longer L4 (session 26). Changes no training
stop_when_sure: 0.99
# ours: that gate only after a look; at the start view the move policy decides, as the reasoning table
# does: the start gate stopped where the table asks for a look and the predictor answers from a peek,
# so each step down took the first-move agreement down (BENCHMARKS.md, sessions 36 and 39). Changes no training
stop_when_sure_from: 1
# ours: and stop wherever more than this many other objects are named (detect_tally's count; two named
# prove the query absent) and the predictor answers no: the table's two-object rule, which the predictor
# alone is not 99% sure of; 1.9 sits under the 2.0-2.2 two fully named objects give (session 39). Changes no training
stop_when_named: 1.9
