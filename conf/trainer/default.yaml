# How neural decoders are trained (models/lightning.py). Every key here works; any other is
# refused by name (models/trainer_options.py). Epochs and early stopping are the model's
# (model.max_epochs, model.patience); decoders fitted in closed form refuse the loop options.
threads: 1               # torch threads per training process (tiny nets: 1 is fastest; parallel runs use the cores)
progress: false          # Lightning progress bar
max_steps: -1            # stop after this many optimiser steps (minibatches) in all; -1 = no limit
gradient_clip_val: null  # clip each minibatch's gradients at this norm (or value); null = no clipping
gradient_clip_algorithm: norm   # norm | value
