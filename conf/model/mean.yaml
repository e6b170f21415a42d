# Predicts the training mean: the floor.
name: mean
kind: mean
history_ms: 0
