# Hydra's own run records go under experiments/, never into the working directory.
run:
  dir: ${paths.experiments_dir}/hydra/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.experiments_dir}/hydra/${hydra.job.name}-multirun/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
