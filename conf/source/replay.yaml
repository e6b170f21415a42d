# A recorded or simulated trial of a canonical dataset (or a recorded session's inputs).
kind: replay
dir: ${dataset.dir}
participant: null              # null: serve's participant, else the decoder's own
block: null                    # null: the participant's first trial
trial: null
session: null                  # a recorded session directory instead of a dataset trial
realtime: true                 # false: as fast as the loop takes it
range: [1000, 1000, 1000, 100, 100, 100]
