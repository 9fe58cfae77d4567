"""S-TA intention inference for every vehicle of one step, on one core: does it fit 10 Hz?

Two measurements, both with ``torch.set_num_threads(1)``:

* ``model``: one batched forward pass of S-TA over all ``--vehicles`` windows of 4 s
  (``(N, 40, 9, 20)`` region vectors), as the attachment runs it once per step;
* ``attachment``: the whole env hook, :class:`~socialrow.intention.attach.IntentionAttachment`
  called with one ``Snapshot`` of ``--vehicles`` vehicles per step (region features of all
  vehicles, ring buffers, batched inference), after a 4 s warm-up so every history is full.

The traffic is synthetic (vehicles spread over 4 lanes and 400 m × N/60, moving at 10–18 m/s
with occasional lateral drift); the model is the shipped checkpoint
(``socialrow/checkpoints/sta_intention.pt``) or, without it, an untrained S-TA of the same
shape. The budget of a 10 Hz step is 100 ms; the output says how much of it inference takes,
judged on the process CPU time (on a busy machine wall time also counts waiting for a core;
both are printed).

Usage::

    python bench/intention_speed.py                    # 150 vehicles, 50 timed steps
    python bench/intention_speed.py --vehicles 60 --steps 100 --json out.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from socialrow.intention import STA, IntentionAttachment, default_checkpoint_path
from socialrow.intention.features import FEATURE_DIM, N_REGIONS
from socialrow.intention.train import load_checkpoint
from socialrow.metrics.snapshot import Snapshot

STEP_BUDGET_MS = 100.0
"""One step at 10 Hz [ms]."""


def _model() -> tuple[torch.nn.Module, str]:
    path = Path(default_checkpoint_path())
    if path.exists():
        return load_checkpoint(path), str(path.name)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        return STA().eval(), "untrained STA (no shipped checkpoint)"


def _traffic(n: int, steps: int, seed: int = 0) -> list[Snapshot]:
    rng = np.random.default_rng(seed)
    length = 400.0 * max(1.0, n / 60)
    s = rng.uniform(0, length, n)
    lane = rng.integers(0, 4, n)
    y = lane * 4.0
    speed = rng.uniform(10, 18, n)
    out = []
    for t in range(steps):
        drift = np.where(rng.random(n) < 0.02, rng.normal(0, 1.0, n), 0.0)
        y = np.clip(y + 0.1 * drift, 0.0, 12.0)
        s = s + 0.1 * speed
        lane = np.clip(np.round(y / 4.0), 0, 3).astype(np.int64)
        out.append(
            Snapshot(
                t_s=0.1 * t,
                ids=np.arange(n),
                x=s,
                y=y,
                heading=0.02 * drift,
                speed=speed,
                length=5.0,
                width=2.0,
                lane=lane,
                s=s,
            )
        )
    return out


def bench(vehicles: int, steps: int, repeats: int) -> dict[str, object]:
    """Median and spread of both measurements [ms per step]."""
    torch.set_num_threads(1)
    model, source = _model()
    lookback = int(getattr(model.config, "lookback_steps", 40))
    g = torch.Generator().manual_seed(0)
    x = torch.randn(vehicles, lookback, N_REGIONS, FEATURE_DIM, generator=g)
    mask = torch.rand(vehicles, lookback, N_REGIONS, generator=g) < 0.6
    model_ms, model_cpu = [], []
    with torch.no_grad():
        model(x, mask)  # warm-up
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            model(x, mask)
            model_ms.append(1e3 * (time.perf_counter() - t0))
            model_cpu.append(1e3 * (time.process_time() - c0))
    attach = IntentionAttachment(model, lookback_s=lookback / 10)
    snapshots = _traffic(vehicles, lookback + steps)
    for snap in snapshots[:lookback]:
        attach(snap)
    attach_ms, attach_cpu = [], []
    for snap in snapshots[lookback:]:
        t0, c0 = time.perf_counter(), time.process_time()
        out = attach(snap)
        attach_ms.append(1e3 * (time.perf_counter() - t0))
        attach_cpu.append(1e3 * (time.process_time() - c0))
    assert out.shape == (vehicles, 3)
    result: dict[str, object] = {
        "vehicles": vehicles,
        "lookback_steps": lookback,
        "model": source,
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    for name, values in (
        ("model_ms", model_ms),
        ("attachment_ms", attach_ms),
        ("model_cpu_ms", model_cpu),
        ("attachment_cpu_ms", attach_cpu),
    ):
        arr = np.asarray(values)
        result[name] = {
            "median": float(np.median(arr)),
            "p10": float(np.percentile(arr, 10)),
            "p90": float(np.percentile(arr, 90)),
            "n": len(arr),
        }
    med = float(np.median(attach_cpu))
    result["fits_10hz"] = med < STEP_BUDGET_MS
    result["share_of_10hz_step"] = med / STEP_BUDGET_MS
    return result


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print (and optionally save) the result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=150, help="vehicles per step")
    parser.add_argument("--steps", type=int, default=50, help="timed attachment steps")
    parser.add_argument("--repeats", type=int, default=20, help="timed model-only passes")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    args = parser.parse_args(argv)
    result = bench(args.vehicles, args.steps, args.repeats)
    m, a = result["model_ms"], result["attachment_ms"]
    mc, ac = result["model_cpu_ms"], result["attachment_cpu_ms"]
    assert isinstance(m, dict) and isinstance(a, dict)
    assert isinstance(mc, dict) and isinstance(ac, dict)
    print(
        f"S-TA intention inference, {args.vehicles} vehicles, 4 s windows, 1 thread "
        f"({result['model']})"
    )
    print("  median per step   wall ms   CPU ms  (wall p10-p90)")
    for label, w, c in (("model forward", m, mc), ("attachment", a, ac)):
        print(
            f"  {label:<15} {w['median']:8.1f} {c['median']:8.1f}  ({w['p10']:.1f}-{w['p90']:.1f})"
        )
    verdict = "fits" if result["fits_10hz"] else "does NOT fit"
    share = 100 * float(result["share_of_10hz_step"])
    print(f"  {verdict} a 10 Hz step on one core: {share:.0f} % of 100 ms (attachment, CPU time)")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
