# @package hydra.launcher
# hydra-submitit-launcher on Slurm (pip install -e '.[slurm]'; README "Scaling out"): one Slurm array task per job.
#   python -m experiments.run -m hydra/launcher=submitit_slurm tracking=server \
#       hydra.launcher.partition=cpu hydra.launcher.timeout_min=120 hydra.launcher.mem_gb=8 ...
# sbatch exports the submitting shell's environment, so SDTG_TRACKING_URI reaches the jobs.
# docs/experiments.md "On a Slurm cluster": partition, time, memory, the tracking server, artifacts.
# Hydra validates this file against the plugin's schema of the same name (every other field of
# hydra-submitit-launcher's SlurmQueueConf keeps its default: qos, account, gres, setup, ...).
# The plugin's launcher, except that the driver waits for every job of the array before it reports
# the ones that died (scancel, node lost): hydra_plugins/sdtg_slurm/launcher.py.
_target_: hydra_plugins.sdtg_slurm.launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # on a file system the compute nodes share
partition: ${oc.env:SDTG_SLURM_PARTITION,null}      # null: the cluster's default partition
timeout_min: 60                                     # Slurm --time, minutes per job
cpus_per_task: 1              # a job is one thread (experiments/__init__.py keeps BLAS at one thread)
mem_gb: 4                     # a walker job peaks under 0.5 GB (sacct MaxRSS, docs/experiments.md)
nodes: 1
tasks_per_node: 1
array_parallelism: 64                               # jobs of the array running at once
# A job that hits the time limit is not resubmitted (its run is closed KILLED; a rerun of the sweep
# completes it). A job Slurm requeues (scontrol requeue, preemption) runs again and reopens its run.
max_num_timeout: 0
