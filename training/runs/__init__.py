"""A training run folder: its assembly, command, callbacks, checkpoints and files.

* :mod:`~training.runs.train_run` — ``TrainConfig`` and ``train(cfg, out)``: config → envs →
  model → callbacks → ``model.learn``;
* :mod:`~training.runs.train_command` — the ``python -m training train`` flags;
* :mod:`~training.runs.sweep` — many runs (algorithm × seed) in parallel, resumable;
* :mod:`~training.runs.callbacks` — the run's extras as SB3 callbacks;
* :mod:`~training.runs.checkpoint` — bit-for-bit resumable checkpoints;
* :mod:`~training.runs.run_folder` — the folder's layout, its record (run.json) and CSV readers (no torch);
* :mod:`~training.runs.run_files` — appending to its CSV logs and JSON state as training goes;
* :mod:`~training.runs.run_lock` — one process per run folder;
* :mod:`~training.runs.eval_curve` — the training curve (``eval_curve.csv``);
* :mod:`~training.runs.trained_agent` — ``load_agent(run_dir)``, a finished or stopped run's agent;
* :mod:`~training.runs.rollout` — the one episode loop (simulate, training curve, evaluation).
"""
