"""Scale-out helpers: a PostgreSQL-backed MLflow server and a Ray head, started and stopped by PID.

For a one-machine trial of ``hydra/launcher=ray tracking=server`` and for
``tests/test_scaling.py``; on a real cluster the same three commands run on their own hosts
(``README "Scaling out"``).  One job per module:

- :mod:`support.cluster.procs`: start a service in its own process group, stop it by PID;
- :mod:`support.cluster.netns`: a loopback-only network namespace;
- :mod:`support.cluster.postgres`: a private PostgreSQL cluster and database;
- :mod:`support.cluster.mlflow_server`: ``mlflow server`` with proxied artifacts;
- :mod:`support.cluster.ray_head`: ``ray start --head --block`` with a token;
- :mod:`support.cluster.stack`: the three together, recorded in ``stack.json``;
- :mod:`support.cluster.runs`: what a tracking server holds, as JSON.

Nothing here imports Ray or MLflow at module level: the stack runs them as programs.
"""
