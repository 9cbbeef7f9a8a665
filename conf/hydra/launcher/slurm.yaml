# Slurm through hydra-submitit-launcher: one job per run of a multirun, e.g.
#   python train.py -m hydra/launcher=slurm hydra.launcher.partition=gpu holdout=21,42 seed=0,1,2 resume=true
# With an NVIDIA GPU on the node SAPIEN renders there (no Mesa needed); torch uses the CPU as written
# today. Resubmitting the same command continues pre-empted runs (resume=true).
defaults:
  - submitit_slurm

name: roep
timeout_min: 1440
nodes: 1
tasks_per_node: 1
cpus_per_task: 8
gpus_per_node: 1
mem_gb: 32
