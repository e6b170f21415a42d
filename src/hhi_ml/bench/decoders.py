"""``make bench ARGS=decoders``.

Training time and test R² of every neural decoder on P01; single-sample inference and stream push."""

from __future__ import annotations

import time

from hhi_ml.bench.common import train_p01


def run() -> None:
    import torch

    targets = {"thesis_mlp": 30.0, "mlp": 10.0, "lagged_mlp": 60.0, "tcn": 60.0, "gru": 60.0}
    for model, target in targets.items():
        result = train_p01(model)
        r2 = "  ".join(f"R² {o} {result.metrics[f'test_r2_{o}']:.3f}" for o in result.decoder.outputs)
        torch.set_num_threads(1)
        infer = _single_sample_ms(result.decoder, result.datamodule.test.inputs)
        push = _stream_push_ms(result.decoder, result.datamodule.frame)
        print(f"{model:<11} fit {result.info['fit_seconds']:6.1f} s (target ≤ {target:.0f} s), "
              f"{len(result.decoder.curves.val)} epochs ({result.decoder.curves.steps} steps), "
              f"{result.info.get('n_train', len(result.datamodule.train))} training samples, {r2}; single-sample "
              f"inference median {infer:.3f} ms, stream push median {push:.3f} ms (targets ≤ 0.2 ms)")


def _single_sample_ms(decoder, windows, repeats: int = 2000) -> float:
    import numpy as np

    x = windows[:1]
    for _ in range(50):
        decoder.predict(x)
    times = []
    for i in range(repeats):
        x = windows[i % len(windows)][None]
        t = time.perf_counter()
        decoder.predict(x)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)


def _stream_push_ms(decoder, frame, repeats: int = 2000) -> float:
    """Median time of one ``stream().push`` (a full window buffered) over a recorded wrench stream."""
    import numpy as np

    samples = frame[list(decoder.inputs)].to_numpy()
    stream = decoder.stream()
    for sample in samples[:decoder.delay + decoder.history + 50]:  # fill the window, warm up
        stream.push(sample)
    times = []
    for i in range(repeats):
        sample = samples[i % len(samples)]
        t = time.perf_counter()
        stream.push(sample)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)
