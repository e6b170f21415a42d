"""One retraining of a participant at a time per tracking store: an exclusive ``flock`` per (store, participant).

Two ``hhi-ml retrain`` processes started together (cron overlapping a slow run, a person starting
one by hand) each take a participant's lock before training it; the second finds it held, works
on other participants first, then waits for it and, once it has it, finds the decoder already
trained on these data. The lock file sits beside a SQLite store (``mlflow.db.retrain-<participant>.lock``);
for a tracking server under ``retrain.lock_dir``, keyed by the URI (:mod:`hhi_ml.locks`): run the
timer on one machine per store.
"""

from __future__ import annotations

import os

from hhi_ml.locks import StoreLock
from hhi_ml.tracking.registry import lock_label


class ParticipantLock(StoreLock):
    """Held for a whole training; moving the alias takes the shorter registry write lock as well
    (:func:`hhi_ml.tracking.registry.write_lock`), so a person's rollback never waits for a training."""

    def __init__(self, uri: str, participant: str, lock_dir: str | os.PathLike):
        super().__init__(uri, lock_label("retrain", participant), lock_dir)
