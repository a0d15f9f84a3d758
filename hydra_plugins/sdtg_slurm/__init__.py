"""sdtg's Hydra launcher for Slurm (``hydra/launcher=submitit_slurm``): see :mod:`hydra_plugins.sdtg_slurm.launcher`.

Hydra instantiates launchers only from the ``hydra_plugins`` namespace package, and imports
every module there when it starts; this one defines its launcher only when the ``slurm``
extra (hydra-submitit-launcher) is installed.
"""
