# python train.py                       the whole curriculum L1 -> L4
# python train.py +stage=L3             one stage, from this experiment's L2 model (or init_from=PATH)
# python train.py -m holdout=21,42 seed=0,1,2
defaults:
  - base_config
  - profile: quick
  - policy: learned
  - logger: csv
  - stage@stages.L1: L1
  - stage@stages.L2: L2
  - stage@stages.L3: L3
  - stage@stages.L4: L4
  - _self_

seed: 0
holdout: none  # none | 21 | 42: object pairs held out of training, drawn from the seed
init_from: null  # a checkpoint to start from (a single stage without an earlier stage in this run)
# holdout=21|42: L1 (one object per scene, so no held-out pair) is taken over from this run when it finished
# L1 with the same settings, instead of training it again; null: always train it
holdout_free_from: ${outputs}/${profile.name}/${policy.name}-holdout_none-seed${seed}
prune_checkpoints: false  # true: delete a finished stage's checkpoints (about 0.5 GB each in quick); reproduce.sh sets it
experiment: ${policy.name}-holdout_${holdout}-seed${seed}
outputs: outputs  # where runs go (reproduce.sh: $ROEP_OUTPUTS)
run_dir: null  # null: Hydra's output directory below (hydra.run.dir=X or, with -m, hydra.sweep.dir/subdir); run_dir=X sets both

# the method: perception, learner and acting groups, each paper | ours, picked by the profile
# (python train.py learner=paper acting=paper; -m learner=paper,ours)
perception:
  weights: ${profile.backbone}  # the frozen backbone: auto | imagenet | random | PATH
  input_size: ${profile.input_size}
  autocast: false  # true: the frozen backbone in float16 on a GPU (bfloat16 on the CPU)

device: auto  # where the agent, loss and replay run: auto (CUDA when present) | cpu | cuda | cuda:N
env:
  workers: 1  # renderer processes, each with its own SAPIEN scene: N | auto (from the core count)
  appearance: fixed  # fixed | random: lights, table, floor and small objects' colours, camera jitter per episode

hydra:
  run:
    dir: ${roep.either:${run_dir},'${outputs}/${profile.name}/${experiment}'}
  sweep:
    dir: ${outputs}/${profile.name}
    # -m learner=paper,ours: each setting swept apart from seed, holdout and policy gets a folder of its own
    subdir: ${roep.under:${hydra.job.override_dirname},${experiment}}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [seed, holdout, policy, profile, outputs, run_dir, resume, evaluate, prune_checkpoints,
                       device, env.workers, logger, test_sets, deterministic]
