"""``hhi-ml train``: fit one decoder, score it on held-out data, log it in MLflow."""

from __future__ import annotations

from omegaconf import DictConfig

from hhi_ml.training import train_decoder


def run(cfg: DictConfig) -> str:
    result = train_decoder(cfg)
    scores = "  ".join(f"{k.removeprefix('test_')}={v:.3f}" for k, v in result.metrics.items() if k.startswith("test_r2"))
    print(f"{result.decoder.model['name']} on {cfg.data.participant}: {scores}  "
          f"({result.info['fit_seconds']:.1f} s, {result.info['n_train']} training samples)")
    print(f"run_id={result.run_id}")
    return result.run_id
