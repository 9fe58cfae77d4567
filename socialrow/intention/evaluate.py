"""Table III (precision, recall, F1, accuracy), confusion matrix (Fig. 7), look-back sweep (Fig. 5).

Metrics are scikit-learn's: macro-averaged precision, recall and F1 over the three classes
(``zero_division=0``) and accuracy, in percent. Every model is trained once per seed on the
same dataset (the seed drives initialisation, shuffling, the validation split and HMM subsets)
and tested on the held-out episodes; a table row is the mean ± sample standard deviation
(``ddof=1``) over the seeds.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.metrics import accuracy_score, confusion_matrix, precision_recall_fscore_support

from socialrow.intention.baselines import HMMConfig
from socialrow.intention.dataset import IntentionDataset, ProgressCallback, Windows
from socialrow.intention.features import CLASSES
from socialrow.intention.train import MODEL_KINDS, MODEL_NAMES, Predictor, TrainConfig, train
from socialrow.journal import atomic_write_text

METRICS: tuple[str, ...] = ("precision", "recall", "f1", "accuracy")
"""Table III columns, in percent."""


@dataclass(frozen=True)
class Scores:
    """Test scores of one trained model [%]."""

    precision: float
    recall: float
    f1: float
    accuracy: float


def scores(y_true: np.ndarray, y_pred: np.ndarray) -> Scores:
    """Macro precision, recall, F1 and accuracy [%] of class predictions (N,)."""
    p, r, f, _ = precision_recall_fscore_support(
        y_true, y_pred, labels=[0, 1, 2], average="macro", zero_division=0
    )
    return Scores(
        100 * float(p), 100 * float(r), 100 * float(f), 100 * float(accuracy_score(y_true, y_pred))
    )


def normalized_confusion(y_true: np.ndarray, y_pred: np.ndarray) -> np.ndarray:
    """(3, 3) confusion matrix, rows = true class normalised to sum 1 (a missing class: zeros)."""
    cm = confusion_matrix(y_true, y_pred, labels=[0, 1, 2]).astype(np.float64)
    totals = cm.sum(axis=1, keepdims=True)
    return np.divide(cm, totals, out=np.zeros_like(cm), where=totals > 0)


@dataclass(frozen=True)
class RunResult:
    """One model trained with one seed, scored on the test windows."""

    model: str
    """Model kind (:data:`~socialrow.intention.train.MODEL_KINDS`)."""
    seed: int
    scores: Scores
    confusion: np.ndarray
    """(3, 3) row-normalised confusion matrix."""
    train_seconds: float
    """Wall time of training [s]."""
    epochs: int
    lookback_steps: int
    train_cpu_seconds: float = 0.0
    """CPU time of training [s]."""


@dataclass(frozen=True)
class SummaryRow:
    """Mean and standard deviation over seeds of one model [%]."""

    model: str
    n_seeds: int
    mean: Scores
    std: Scores


def run_model(
    kind: str,
    dataset: IntentionDataset,
    seed: int,
    train_config: TrainConfig | None = None,
    hmm: HMMConfig | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[RunResult, Predictor]:
    """Train ``kind`` with ``seed`` on ``dataset.train`` and score it on ``dataset.test``."""
    if len(dataset.test) == 0:
        raise ValueError("the dataset has no test windows")
    predictor = train(
        kind, dataset.train, seed=seed, config=train_config, hmm=hmm, progress=progress
    )
    y_pred = predictor.predict(dataset.test)
    result = RunResult(
        model=kind,
        seed=seed,
        scores=scores(dataset.test.label, y_pred),
        confusion=normalized_confusion(dataset.test.label, y_pred),
        train_seconds=predictor.history.seconds,
        epochs=len(predictor.history.train_loss) or 1,
        lookback_steps=dataset.lookback_steps,
        train_cpu_seconds=predictor.history.cpu_seconds,
    )
    return result, predictor


RunCallback = Callable[["RunResult"], None]
"""Called with every finished run (e.g. to append it to a file)."""


def intention_table(
    dataset: IntentionDataset,
    models: Sequence[str] = MODEL_KINDS,
    seeds: Sequence[int] = (0, 1, 2),
    train_config: TrainConfig | None = None,
    hmm: HMMConfig | None = None,
    progress: ProgressCallback | None = None,
    done: Sequence[RunResult] = (),
    on_result: RunCallback | None = None,
) -> list[RunResult]:
    """Train and test every model with every seed (Table III's runs).

    Args:
        dataset: train and test windows.
        models: model kinds, in row order.
        seeds: training seeds.
        train_config: optimisation of the neural models.
        hmm: HMM settings.
        progress: ``("runs", done, total)`` after each run.
        done: runs finished earlier (resuming): their (model, seed) are not run again.
        on_result: called with each new run as soon as it is finished.

    Returns:
        All runs (``done`` ones included) in (model, seed) order.
    """
    unknown = [m for m in models if m not in MODEL_KINDS]
    if unknown:
        raise ValueError(f"unknown model(s) {', '.join(unknown)}; use {', '.join(MODEL_KINDS)}")
    finished = {(r.model, r.seed): r for r in done}
    results = []
    total = len(models) * len(seeds)
    for kind in models:
        for seed in seeds:
            result = finished.get((kind, seed))
            if result is None:
                result = run_model(kind, dataset, seed, train_config, hmm)[0]
                if on_result is not None:
                    on_result(result)
            results.append(result)
            if progress is not None:
                progress("runs", len(results), total)
    return results


def run_to_dict(run: RunResult) -> dict[str, Any]:
    """A run as JSON-ready values (one line of a runs.jsonl)."""
    out = dataclasses.asdict(run)
    out["confusion"] = run.confusion.tolist()
    return out


def run_from_dict(data: dict[str, Any]) -> RunResult:
    """Inverse of :func:`run_to_dict`."""
    fields = dict(data)
    fields["scores"] = Scores(**fields["scores"])
    fields["confusion"] = np.asarray(fields["confusion"], dtype=np.float64)
    known = {f.name for f in dataclasses.fields(RunResult)}
    return RunResult(**{k: v for k, v in fields.items() if k in known})


def summarize(results: Sequence[RunResult]) -> list[SummaryRow]:
    """Mean ± std (ddof=1; 0 for one seed) per model, in first-seen order."""
    rows = []
    for kind in dict.fromkeys(r.model for r in results):
        runs = np.array(
            [[getattr(r.scores, m) for m in METRICS] for r in results if r.model == kind]
        )
        std = runs.std(axis=0, ddof=1) if len(runs) > 1 else np.zeros(len(METRICS))
        rows.append(SummaryRow(kind, len(runs), Scores(*runs.mean(axis=0)), Scores(*std)))
    return rows


def table_markdown(rows: Sequence[SummaryRow]) -> str:
    """Table III as Markdown: ``mean ± std`` in percent, the best mean of each column in bold."""
    best = {m: max(getattr(r.mean, m) for r in rows) for m in METRICS} if rows else {}
    lines = ["| Model | Pr (%) | Re (%) | F1 (%) | Acc (%) | seeds |", "|---|---|---|---|---|---|"]
    for r in rows:
        cells = []
        for m in METRICS:
            text = f"{getattr(r.mean, m):.1f} ± {getattr(r.std, m):.1f}"
            cells.append(f"**{text}**" if np.isclose(getattr(r.mean, m), best[m]) else text)
        lines.append(f"| {MODEL_NAMES.get(r.model, r.model)} | {' | '.join(cells)} | {r.n_seeds} |")
    return "\n".join(lines) + "\n"


def write_table(results: Sequence[RunResult], out_dir: str | Path) -> dict[str, Path]:
    """Write ``table3.md`` (summary), ``table3.csv`` (summary) and ``runs.csv`` (every run).

    Returns:
        The paths by name.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = summarize(results)
    paths = {"markdown": out / "table3.md", "summary": out / "table3.csv", "runs": out / "runs.csv"}
    atomic_write_text(paths["markdown"], table_markdown(rows))
    summary = io.StringIO()
    writer = csv.writer(summary)
    writer.writerow(
        ["model", "n_seeds", *(f"{m}_mean" for m in METRICS), *(f"{m}_std" for m in METRICS)]
    )
    for r in rows:
        writer.writerow(
            [
                r.model,
                r.n_seeds,
                *(f"{getattr(r.mean, m):.3f}" for m in METRICS),
                *(f"{getattr(r.std, m):.3f}" for m in METRICS),
            ]
        )
    atomic_write_text(paths["summary"], summary.getvalue())
    runs = io.StringIO()
    writer = csv.writer(runs)
    writer.writerow(
        [
            "model",
            "seed",
            "lookback_steps",
            *METRICS,
            "train_seconds",
            "train_cpu_seconds",
            "epochs",
        ]
    )
    for run in results:
        writer.writerow(
            [
                run.model,
                run.seed,
                run.lookback_steps,
                *(f"{getattr(run.scores, m):.3f}" for m in METRICS),
                f"{run.train_seconds:.2f}",
                f"{run.train_cpu_seconds:.2f}",
                run.epochs,
            ]
        )
    atomic_write_text(paths["runs"], runs.getvalue())
    return paths


def plot_confusion(confusion: np.ndarray, path: str | Path, title: str = "S-TA") -> Path:
    """Fig. 7: a row-normalised (3, 3) confusion matrix as a PNG heat map with the values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ["Left", "Keep", "Right"]
    fig, ax = plt.subplots(figsize=(4.2, 3.6), dpi=150)
    image = ax.imshow(confusion, vmin=0.0, vmax=1.0, cmap="Blues")
    for i in range(3):
        for j in range(3):
            ax.text(
                j,
                i,
                f"{confusion[i, j]:.2f}",
                ha="center",
                va="center",
                color="white" if confusion[i, j] > 0.5 else "black",
            )
    ax.set_xticks(range(3), names)
    ax.set_yticks(range(3), names)
    ax.set_xlabel("predicted intention")
    ax.set_ylabel("true intention")
    ax.set_title(f"Normalized confusion matrix\n{title}", fontsize=10)
    fig.colorbar(image, ax=ax, fraction=0.046)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def mean_confusion(results: Sequence[RunResult], model: str = "sta") -> np.ndarray:
    """Mean (3, 3) normalised confusion matrix of ``model`` over its seeds."""
    mats = [r.confusion for r in results if r.model == model]
    if not mats:
        raise ValueError(f"no run of {model!r}")
    return np.mean(mats, axis=0)


def lookback_sweep(
    dataset: IntentionDataset,
    lookbacks_s: Sequence[float] = (1, 2, 3, 4, 5, 6),
    model: str = "sta",
    seeds: Sequence[int] = (0, 1, 2),
    train_config: TrainConfig | None = None,
    progress: ProgressCallback | None = None,
    done: Sequence[RunResult] = (),
    on_result: RunCallback | None = None,
) -> list[RunResult]:
    """Fig. 5: train ``model`` on the same windows cropped to each look-back.

    ``dataset`` must have been cut with the longest look-back; every window is cropped to its
    last ``lookback_s / dt`` steps, so all look-backs share the same samples and labels (end
    times), and only the history the model sees changes. ``done`` and ``on_result`` resume
    and record runs as in :func:`intention_table` (keyed by look-back and seed).
    """
    dt = float(dataset.metadata.get("layout", {}).get("dt_s", 0.1))
    steps = [round(s / dt) for s in lookbacks_s]
    if max(steps) > dataset.lookback_steps or min(steps) < 1:
        raise ValueError(
            f"look-backs must be within (0, {dataset.lookback_steps * dt:g}] s "
            f"for this dataset, got {list(lookbacks_s)}"
        )
    finished = {(r.lookback_steps, r.seed): r for r in done if r.model == model}
    results = []
    total = len(steps) * len(seeds)
    for n in steps:
        cropped = dataset.crop(n)
        for seed in seeds:
            result = finished.get((n, seed))
            if result is None:
                result = run_model(model, cropped, seed, train_config)[0]
                if on_result is not None:
                    on_result(result)
            results.append(result)
            if progress is not None:
                progress("runs", len(results), total)
    return results


def sweep_rows(results: Sequence[RunResult], dt_s: float = 0.1) -> list[tuple[float, SummaryRow]]:
    """(look-back [s], mean ± std) per look-back, ascending."""
    out = []
    for n in sorted({r.lookback_steps for r in results}):
        row = summarize([r for r in results if r.lookback_steps == n])[0]
        out.append((n * dt_s, row))
    return out


def write_sweep(
    results: Sequence[RunResult], out_dir: str | Path, dt_s: float = 0.1
) -> dict[str, Path]:
    """Write ``lookback.csv`` and the Fig. 5 plot ``lookback.png`` (P/R/F1 ± std vs look-back)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = sweep_rows(results, dt_s)
    csv_path = out / "lookback.csv"
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(
        ["lookback_s", "n_seeds", *(f"{m}_mean" for m in METRICS), *(f"{m}_std" for m in METRICS)]
    )
    for lb, r in rows:
        writer.writerow(
            [
                f"{lb:g}",
                r.n_seeds,
                *(f"{getattr(r.mean, m):.3f}" for m in METRICS),
                *(f"{getattr(r.std, m):.3f}" for m in METRICS),
            ]
        )
    atomic_write_text(csv_path, text.getvalue())
    fig, ax = plt.subplots(figsize=(5, 3.4), dpi=150)
    xs = [lb for lb, _ in rows]
    for metric, label, marker in (
        ("precision", "Precision", "o"),
        ("recall", "Recall", "s"),
        ("f1", "F1-score", "^"),
    ):
        mean = np.array([getattr(r.mean, metric) for _, r in rows])
        std = np.array([getattr(r.std, metric) for _, r in rows])
        ax.errorbar(xs, mean, yerr=std, marker=marker, capsize=3, label=label)
    ax.set_xlabel("look-back window [s]")
    ax.set_ylabel("macro score [%]")
    ax.set_title("S-TA performance vs look-back")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    png = out / "lookback.png"
    fig.savefig(png)
    plt.close(fig)
    return {"csv": csv_path, "plot": png}


def per_density_scores(predictor: Predictor, test: Windows) -> dict[float, Scores]:
    """Test scores split by the episodes' traffic density [veh/km] (NaN density skipped)."""
    proba = predictor.predict_proba(test)
    out = {}
    for density in np.unique(test.density_veh_km[np.isfinite(test.density_veh_km)]):
        sel = test.density_veh_km == density
        out[float(density)] = scores(test.label[sel], proba[sel].argmax(1))
    return out


__all__ = [
    "CLASSES",
    "METRICS",
    "RunCallback",
    "RunResult",
    "Scores",
    "SummaryRow",
    "intention_table",
    "lookback_sweep",
    "mean_confusion",
    "normalized_confusion",
    "per_density_scores",
    "plot_confusion",
    "run_from_dict",
    "run_model",
    "run_to_dict",
    "scores",
    "summarize",
    "sweep_rows",
    "table_markdown",
    "write_sweep",
    "write_table",
]
