# @package hydra.launcher
# hydra-submitit-launcher on Slurm (pip install -e '.[slurm]'; README "Scaling out"): one Slurm array task per job.
#   python -m experiments.run -m hydra/launcher=submitit_slurm tracking=server \
#       hydra.launcher.partition=cpu hydra.launcher.timeout_min=120 hydra.launcher.cpus_per_task=4 ...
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
cpus_per_task: 2                                    # EM is numpy/BLAS: 2 threads per job
mem_gb: 4
nodes: 1
tasks_per_node: 1
array_parallelism: 64                               # jobs of the array running at once
setup:                        # lines of the sbatch script before the job: BLAS/OpenMP threads = the job's CPUs
  - export OMP_NUM_THREADS=$SLURM_CPUS_PER_TASK OPENBLAS_NUM_THREADS=$SLURM_CPUS_PER_TASK MKL_NUM_THREADS=$SLURM_CPUS_PER_TASK
# A job that hits the time limit is not resubmitted (its run is closed KILLED; a rerun of the sweep
# completes it). A job Slurm requeues (scontrol requeue, preemption) runs again and reopens its run.
max_num_timeout: 0
