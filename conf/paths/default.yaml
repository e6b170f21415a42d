# Every path a job uses, absolute. HHI_ML_ROOT moves the whole workspace (data and experiments).
root_dir: ${abspath:${oc.env:HHI_ML_ROOT,.}}
data_dir: ${paths.root_dir}/data
experiments_dir: ${paths.root_dir}/experiments
