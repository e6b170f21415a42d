# A canonical dataset directory (see src/hhi_ml/dataset/schema.py).
dir: ${paths.data_dir}/sim
participants: all        # or a list, e.g. [P01, P03]
overwrite: false         # replace a non-simulated dataset? (a simulated one is always regenerated)
