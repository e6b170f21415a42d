"""``hhi-ml loop-train dataset.dir=D data.participant=P model=… loop.rounds=K backend=…``: a decoder
trained in the loop behind the participant's simulated leader (:mod:`hhi_ml.looptrain`).

Writes ``OUT/loop_train.json`` and a loop-train parent run whose children are the rounds; the
last line is ``run_id=<the final round's run>``, whose ``decoder`` is a model like any other.
"""

from __future__ import annotations

from omegaconf import DictConfig

from hhi_ml.looptrain.train import train_in_loop


def run(cfg: DictConfig) -> str:
    result = train_in_loop(cfg)
    print(f"wrote {result['path']}; parent run {result['parent_run_id']}; {len(result['rounds']) - 1} rounds in "
          f"{result['seconds']:.0f} s")
    print(f"run_id={result['final_run_id']}")
    return result["final_run_id"]
