"""Sweeps and searches: many experiments, in worker processes here or as Ray Tune trials.

- :mod:`~mbtrpo.sweep.files`: sweep files (grids of experiments, includes, task imports);
- :mod:`~mbtrpo.sweep.run`: ``mbtrpo sweep``: what is left to run and the executor's choice;
- :mod:`~mbtrpo.sweep.processes`: the worker-process executor (no Ray);
- :mod:`~mbtrpo.sweep.ray_tune`: the Ray executor: cluster connection, resource and storage
  checks, Tune trials;
- :mod:`~mbtrpo.sweep.trial`: the one trial body of both executors and of searches;
- :mod:`~mbtrpo.sweep.reports`: what trials report and the lines the driver prints;
- :mod:`~mbtrpo.sweep.tune`, :mod:`~mbtrpo.sweep.tune_file` and :mod:`~mbtrpo.sweep.tune_journal`:
  ``mbtrpo tune`` (Optuna);
- :mod:`~mbtrpo.sweep.tracking`: TensorBoard and MLflow;
- :mod:`~mbtrpo.sweep.estimate` and :mod:`~mbtrpo.sweep.dry_run`: ``--dry-run``.

Nothing is imported here, so that importing one module does not load the others.
"""
