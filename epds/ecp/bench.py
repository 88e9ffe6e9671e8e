"""Inference time of a trained energy model for a batch of drones (the scheduler's case).

Each drone observes the first ``--share`` of a held-out segment; the model predicts the rest
(Algorithm 1, chained) and the battery model turns the predicted voltage into energy. Timed:
one batched forward pass (``len_in`` samples in, ``len_pred`` out, for every drone), the whole
prediction of the batch, and the same drones predicted one by one. One torch thread, as the
scheduler runs it.

``python -m epds.ecp.bench [--model data/models/default] [--dataset data/sample_dataset]
[--drones 50] [--share 0.2] [--repeats 20] [--json]``
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from epds.core.errors import SkywayError


def _median_s(call, repeats: int) -> float:
    call()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def measure(model: Path, dataset: Path, drones: int, share: float, repeats: int) -> dict:
    import torch

    from epds.ecp.data import load_config, load_dataset
    from epds.ecp.predict import load_predictor

    config = load_config()
    predictor = load_predictor(model, config)
    torch.set_num_threads(1)
    forecaster = predictor.forecaster
    segments = [s for s in load_dataset(dataset, config).segments
                if math.ceil(share * len(s)) >= forecaster.len_in]
    if not segments:
        raise SkywayError(f"{dataset}: no segment is long enough for a {forecaster.len_in}-sample window "
                          f"after {100 * share:g} % of it; use a longer dataset or a larger --share")
    chosen = [segments[i % len(segments)] for i in range(drones)]
    histories = [s.slice(0, math.ceil(share * len(s))) for s in chosen]
    steps = [len(s) - len(h) for s, h in zip(chosen, histories, strict=True)]
    net = forecaster.model.eval()
    window = torch.zeros(drones, forecaster.len_in, forecaster.pipeline.n_inputs)

    def forward():
        with torch.inference_mode():
            net(window)

    energy = predictor.energy
    nominal = predictor.nominal.for_histories(histories)
    sequences = forecaster.forecast(histories, steps)
    start = energy.initial_state(histories, nominal)
    longest = max(len(s) for s in sequences)
    volts = np.stack([np.concatenate([s, np.full(longest - len(s), s[-1])]) for s in sequences])
    forecaster.calls = 0
    forecaster.forecast(histories, steps)
    return {
        "model": str(model), "drones": drones, "len_in": forecaster.len_in, "len_pred": forecaster.len_pred,
        "chained_forward_passes": forecaster.calls,
        "forecast_ms": 1000 * _median_s(lambda: forecaster.forecast(histories, steps), repeats),
        "cell_state_ms": 1000 * _median_s(lambda: energy.initial_state(histories, nominal), repeats),
        "inversion_ms": 1000 * _median_s(lambda: start.cells.invert(start.state, volts, energy.period_s), repeats),
        "samples_predicted_mean": statistics.fmean(steps), "samples_predicted_most": max(steps),
        "forward_pass_ms": 1000 * _median_s(forward, repeats),
        "batch_prediction_ms": 1000 * _median_s(lambda: predictor.predict_histories(histories, steps), repeats),
        "one_by_one_ms": 1000 * _median_s(
            lambda: [predictor.predict_histories([h], [k]) for h, k in zip(histories, steps, strict=True)],
            max(1, repeats // 10)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m epds.ecp.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=Path("data/models/default"))
    parser.add_argument("--dataset", type=Path, default=Path("data/sample_dataset"))
    parser.add_argument("--drones", type=int, default=50)
    parser.add_argument("--share", type=float, default=0.2, help="share of each segment observed")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        if args.drones < 1 or args.repeats < 1 or not 0 < args.share < 1:
            raise SkywayError("--drones and --repeats must be at least 1 and --share within (0, 1)")
        result = measure(args.model, args.dataset, args.drones, args.share, args.repeats)
    except SkywayError as exc:
        print(f"epds.ecp.bench: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(f"energy model {result['model']} (input {result['len_in']}, prediction {result['len_pred']} samples), "
          f"{result['drones']} drones, {result['samples_predicted_mean']:.0f} samples predicted each on average")
    print(f"one batched forward pass      {result['forward_pass_ms']:8.2f} ms")
    print(f"whole prediction, batched     {result['batch_prediction_ms']:8.2f} ms (Algorithm 1 and energy), of which")
    print(f"  vbat forecast               {result['forecast_ms']:8.2f} ms ({result['chained_forward_passes']} chained "
          "forward pass(es) and their inputs)")
    print(f"  cell state from the window  {result['cell_state_ms']:8.2f} ms")
    print(f"  vbat to current (inversion) {result['inversion_ms']:8.2f} ms")
    print(f"whole prediction, one by one  {result['one_by_one_ms']:8.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
