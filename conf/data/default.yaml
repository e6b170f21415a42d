# What a decoder learns from: one participant's (wrench window → twist) samples.
dir: ${dataset.dir}
participant: P01
inputs: all              # all | planar (Fx, Fz, Ty) | forces | torques | a list, e.g. [Fx, Fz, Ty]
outputs: [v, omega]      # any labelled columns
delay_ms: 0              # forces from this much earlier than the twist they predict (0-300+), in whole samples (halves up)
history_ms: ${model.history_ms}   # span of past wrench in each window (sequence models), in whole samples
window: ${oc.select:model.window,true}  # true: learn from the 2.5-6 m window; false = whole trials, "with transients" (a model may set its own default, model.window)
split:
  kind: trial            # trial: whole trials held out | kfold: trial folds | block: whole blocks held out | block_kfold: block folds | thesis: the study's random samples
  test: 0.2
  val: 0.2
  folds: 5               # kfold, block_kfold only
  fold: 0                # kfold, block_kfold only
  seed: ${seed}
limit_s: null            # learn from only the first limit_s seconds of training data (adaptation)
scale_inputs: true       # z-score inputs with training statistics (outputs are always z-scored)
