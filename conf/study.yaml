# hhi-ml study experiment=q0|q0_1|q1|q2|all|thesis profile=quick|full dataset.dir=… tracking.uri=… out=…
defaults:
  - paths: default
  - dataset: sim
  - data: default
  - model: mlp
  - trainer: default
  - tracking: default
  - hydra: default
  - profile: quick
  - experiment: all
  - _self_

seed: 0
study:
  # Where the decoders train: local (worker processes here, study.n_jobs) | submitit (jobs on a
  # cluster through submitit, docs/scaling.md "The study on a cluster"). Lock, keys and analysis
  # stay on this machine either way.
  executor: local
  # Decoders of one network shape and schedule (Q2's shifts × seeds × folds, Q0-1's subsets of one
  # width, …) train together as one batched network, each with its own data, seed, early stopping
  # and MLflow run (src/hhi_ml/batched). false: every decoder alone, as before.
  batched: true
  batch_size: auto         # members per batch at most: auto (16) or a number
  batch_memory_mb: 1024    # and what one batch may take (estimated from the configs)
  submitit:
    cluster: slurm           # slurm | local (processes on this machine: a dry run) | debug (in this process)
    folder: ${paths.experiments_dir}/${study.name}/submitit   # logs, pickles, jobs.json: shared with the nodes
    partition: null          # SLURM partition (null: the cluster's default)
    cpus_per_task: 1         # each job trains on one torch thread
    mem_gb: 4
    timeout_min: 60          # per submitit job (all of its jobs_per_task decoders)
    array_parallelism: 32    # submitit jobs running at once (SLURM: the array's %N; local: processes)
    jobs_per_task: 1         # study jobs per submitit job: batch short decoders (a SLURM job costs seconds to start)
    setup: []                # shell lines before each SLURM job, e.g. ["source /srv/hhi-ml/.venv/bin/activate"]
    extra: {}                # more submitit parameters, e.g. {slurm_account: lab, slurm_qos: normal}
    poll_s: 2                # how often the login node looks at its jobs
    cancel_on_exit: true     # a study ending on an error or Ctrl-C cancels its jobs (a killed one leaves them)
out: ${paths.experiments_dir}/${study.name}     # experiments/<study>/report.md, results.json, figures/
hydra:
  job:
    name: study
  # The study's question selectors (experiment=q0|…|all|thesis) are in conf/study/experiment/, a
  # folder only this verb searches: `hhi-ml train experiment=q2` is an unknown experiment, not a
  # silent no-op. ${conf_dir:} is the tree in use (the checkout's conf/, or the wheel's copy).
  searchpath:
    - file://${conf_dir:}/study
