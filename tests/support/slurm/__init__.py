"""A one-node Slurm cluster on this machine, started and stopped by PID (for CI and ``tests/test_slurm.py``).

Debian's ``slurm-wlm`` 22.05 with accounting, everything private to one folder (default
``/var/tmp/sdtg-slurm``, or ``$SDTG_SLURM_ROOT``): its own munge key and socket, its own
MariaDB for ``slurmdbd`` (submitit follows its jobs with ``sacct``), a generated
``slurm.conf`` for this host (its real hostname, 2 CPUs, one partition, requeue allowed, and
only plugins that need no cgroups and no systemd: ``proctrack/linuxproc``, ``task/affinity``,
``jobacct_gather/linux``).  One job per module:

- :mod:`support.slurm.conf`: the node as ``slurmd -C`` sees it, ``slurm.conf`` and ``slurmdbd.conf``;
- :mod:`support.slurm.munge`: ``munged`` with a key and socket of its own;
- :mod:`support.slurm.mariadb`: a private MariaDB server and the accounting database;
- :mod:`support.slurm.cluster`: the five daemons together, recorded in ``cluster.json``, the
  readiness check (``sinfo``, ``srun hostname``) and the stop;
- :mod:`support.slurm.jobs`: what a test asks Slurm (``sacct``, ``scancel``, ``scontrol requeue``).

The command line is ``python -m support.slurm up|down|status|env`` (``.ci/setup.d/60-slurm.sh``
runs ``up``).  Needs root (the daemons run as root, jobs as the submitting user).
"""
