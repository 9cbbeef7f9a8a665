# python evaluate.py checkpoint=PATH                 PATH: a .pt, a stage directory or a run directory
# python evaluate.py checkpoint=PATH mover=oracle    the oracle's moves with this model's predictor
defaults:
  - base_evaluate
  - _self_

checkpoint: ???
test_sets: null  # null: L1..L4, plus L2/L3-training and L2/L3-holdout for a model trained with a holdout; or L1-validation..L4-validation (alone: eval_validation.json)
episodes: null  # null: the checkpoint's profile.test_episodes
mover: null  # null: the policy it was trained with; or learned | passive | random | exhaustive | oracle
batch: 50
# what counts as seen, for the oracle's stop rule and table_agreement, best_side_share:
seen_share: 0.5  # this share of an object's silhouette unoccluded
seen_pixels: 40  # and this many of its pixels in the checkpoint's frames,
seen_of_largest: 0.8  # or, for an object that never shows that many, this share of the most it shows from any view
device: auto  # auto (CUDA when present) | cpu | cuda | cuda:N
workers: 1  # renderer processes: N | auto
autocast: null  # null: the backbone's precision as trained; true | false
greedy_moves: null  # how a learned move policy acts: null (its run's acting group's) | argmax | move_or_stop
stop_when_sure: null  # stop where the predictor is surer of its answer than this: null (its run's acting group's) | a probability in [0.5, 1.0] (1.0: never)
stop_when_sure_from: null  # that gate from the view after this many moves on: null (its run's acting group's) | 0 (every view) | 1 ...
stop_when_named: null  # stop where more than this many other objects are named and the answer is no: null (its run's acting group's) | a count in [0, 20] (20: never)
tag: null  # the eval file's name: null (eval.json; eval_<mover>.json) | NAME (eval_NAME.json), e.g. for another way of acting beside the model's own figures

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null
  job:
    chdir: false
