# Ridge regression on lagged (z-scored) wrench features.
name: ridge
kind: ridge
history_ms: 200
alpha: 1.0
