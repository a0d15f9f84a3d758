# @package hydra.launcher
# hydra-ray-launcher against an existing Ray cluster (pip install -e '.[ray]'; README "Scaling out"):
#   python -m experiments.run -m hydra/launcher=ray tracking=server structure=diag,dtg hmm.n_states=2,3
# Each job is one Ray task. Inspect with `... --cfg all --resolve -p hydra.launcher`.
# Hydra validates this file against the plugin's schema of the same name (it prints a
# deprecation notice about that matching; harmless in hydra-core 1.3).
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:                        # keyword arguments of ray.init(), in the driver
    # The head's GCS address (`ray start --head --port=6379` prints it): RAY_ADDRESS or an
    # override hydra.launcher.ray.init.address=HOST:6379; "auto" finds a head on this machine.
    address: ${oc.env:RAY_ADDRESS,auto}
    # The launcher adds object_store_memory=75 MB unless the key exists, and ray.init() refuses
    # any value when it connects to an existing cluster: keep it null (the cluster decides).
    object_store_memory: null
    runtime_env:
      env_vars:
        # Workers resolve the job's config in their own environment (that of `ray start`):
        # hand them the tracking URI this driver resolved.
        SDTG_TRACKING_URI: ${tracking.uri}
  remote:                      # keyword arguments of ray.remote() for each job
    num_cpus: 1
    # A job whose worker dies (killed, out of memory, node lost) is not re-run by Ray: its MLflow
    # run is left unfinished, the sweep fails with Ray's WorkerCrashedError, and running the same
    # sweep again completes only the configurations without a finished run. Set 3 to let Ray
    # retry on preemptible nodes instead.
    max_retries: 0
