"""The paper's own values (Wang et al., SF-HLDM), Tables III–VI, transcribed from its LaTeX source.

Keys are socialrow's names, never the paper's: agent labels (:data:`AGENT_LABELS`), intention
model kinds (:data:`INTENTION_KINDS`, as :data:`socialrow.intention.train.MODEL_KINDS`),
density presets (``low`` / ``medium`` / ``high``, :data:`socialrow.envs.densities.DENSITY_PRESETS`)
and metric keys (:data:`socialrow.evaluate.TABLE_COLUMNS`,
:data:`socialrow.intention.evaluate.METRICS`). The paper reports no collision count, so
``collisions`` is never a key here.

Densities: Table V gives low (60 veh/km), medium (100 veh/km) and high (150 veh/km) density
(§IV-D). Tables IV and VI name no density; their experiments (§IV-A, §IV-E) populate CARLA's
Town 3 with 100 autopilot / NPC vehicles ("a dynamic and time-varying traffic flow"), which
socialrow reads as its medium density, 100 veh/km. They are separate runs from Table V's
medium rows (SF-HLDM: 15.440 m/s in Tables IV and VI, 14.876 m/s in Table V).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from socialrow.evaluate import TABLE_COLUMNS

AGENT_LABELS: dict[str, str] = {
    "DDQN": "ddqn",
    "DQfD": "dqfd",
    "BC+D3QN": "bc-d3qn",
    "DulDQN": "dueling-dqn",
    "SF-HLDM": "sf-hldm",
    "SF-HLDM-S": "sf-hldm-s",
    "SF-HLDM-E": "sf-hldm-e",
}
"""The paper's decision-making model names (Tables IV–VI) → socialrow agent labels."""

INTENTION_KINDS: dict[str, str] = {
    "HMM-BF": "hmm-bf",
    "HMM-AIO": "hmm-aio",
    "LSTM-RNN": "lstm-rnn",
    "Bi-LSTM": "bi-lstm",
    "SlowFast": "slowfast",
    "Our proposed": "sta",
}
"""The paper's intention model names (Table III; "Our proposed" is the S-TA model) →
socialrow's intention model kinds."""

DRIVING_METRICS: tuple[str, ...] = tuple(key for key, _ in TABLE_COLUMNS if key != "collisions")
"""The metrics of Tables IV–VI, in the paper's column order (average velocity [m/s], average
acceleration [m/s²], average yaw rate [rad/s], minimum THW [s], ROW violations and lane
changes per episode)."""

DRIVING_DIGITS: dict[str, int] = {
    "avg_speed_mps": 3,
    "avg_abs_accel_mps2": 3,
    "avg_abs_yaw_rate_radps": 3,
    "min_thw_s": 3,
    "row_violations": 1,
    "lane_changes": 1,
}
"""Decimals the paper prints for each metric of Tables IV–VI."""

INTENTION_DIGITS = 1
"""Decimals the paper prints in Table III."""


@dataclass(frozen=True)
class DrivingTable:
    """One of the paper's driving tables (IV, V or VI)."""

    name: str
    """The paper's table number, e.g. ``"Table IV"``."""
    caption: str
    """The paper's caption."""
    densities: tuple[str, ...]
    """Densities of the table's rows, in the paper's order (one for Tables IV and VI)."""
    agents: tuple[str, ...]
    """Agent labels of the table's rows, in the paper's order."""
    values: Mapping[str, Mapping[str, Mapping[str, float]]]
    """``values[density][agent][metric]``, metrics of :data:`DRIVING_METRICS`, as printed."""

    def value(self, density: str, agent: str, metric: str) -> float | None:
        """The paper's value of one cell; None where the paper has none."""
        return self.values.get(density, {}).get(agent, {}).get(metric)


@dataclass(frozen=True)
class PaperScore:
    """One Table III cell: mean ± spread [%] as printed."""

    mean: float
    """[%]"""
    spread: float
    """The ± half of the cell [%] (the paper does not say what it is; socialrow's is the
    sample standard deviation over seeds)."""


@dataclass(frozen=True)
class IntentionTable:
    """The paper's intention-inference table (III)."""

    name: str
    """``"Table III"``."""
    caption: str
    """The paper's caption."""
    models: tuple[str, ...]
    """Intention model kinds of the rows, in the paper's order."""
    values: Mapping[str, Mapping[str, PaperScore]]
    """``values[model][metric]``, metrics of :data:`socialrow.intention.evaluate.METRICS`."""

    def value(self, model: str, metric: str) -> PaperScore | None:
        """The paper's value of one cell; None where the paper has none."""
        return self.values.get(model, {}).get(metric)


def _row(*numbers: float) -> dict[str, float]:
    return dict(zip(DRIVING_METRICS, numbers, strict=True))


def _scores(*pairs: tuple[float, float]) -> dict[str, PaperScore]:
    metrics = ("precision", "recall", "f1", "accuracy")
    return {m: PaperScore(mean, spread) for m, (mean, spread) in zip(metrics, pairs, strict=True)}


TABLE_III = IntentionTable(
    name="Table III",
    caption="Results of Driving Intention Recognition",
    models=("hmm-bf", "hmm-aio", "lstm-rnn", "bi-lstm", "slowfast", "sta"),
    values={
        "hmm-bf": _scores((77.2, 1.7), (75.2, 1.6), (76.2, 1.6), (79.3, 1.5)),
        "hmm-aio": _scores((79.4, 2.3), (76.8, 1.3), (78.1, 1.7), (80.1, 2.2)),
        "lstm-rnn": _scores((82.0, 1.5), (80.5, 1.0), (81.2, 1.2), (84.5, 1.3)),
        "bi-lstm": _scores((86.2, 1.0), (85.1, 1.5), (85.6, 1.2), (87.2, 0.9)),
        "slowfast": _scores((89.5, 1.0), (87.9, 1.3), (88.7, 1.1), (91.5, 1.2)),
        "sta": _scores((92.5, 2.0), (92.1, 1.5), (92.3, 0.8), (93.6, 0.8)),
    },
)
"""Table III, "Results of Driving Intention Recognition": precision, recall, F1 and accuracy [%]
of the intention models, mean ± spread."""

TABLE_IV = DrivingTable(
    name="Table IV",
    caption="Performance Metrics of Different Models",
    densities=("medium",),
    agents=("ddqn", "dqfd", "bc-d3qn", "dueling-dqn", "sf-hldm"),
    values={
        "medium": {
            "ddqn": _row(12.707, 0.516, 0.132, 0.388, 8.8, 5.5),
            "dqfd": _row(12.844, 0.634, 0.053, 0.520, 8.2, 5.7),
            "bc-d3qn": _row(15.059, 0.682, 0.038, 0.799, 5.6, 2.8),
            "dueling-dqn": _row(11.704, 2.154, 0.145, 0.280, 9.8, 4.3),
            "sf-hldm": _row(15.440, 0.395, 0.015, 1.133, 1.8, 1.1),
        }
    },
)
"""Table IV, "Performance Metrics of Different Models": the decision-making models in Town 3
with 100 vehicles (socialrow: medium density, see the module docstring)."""

TABLE_V = DrivingTable(
    name="Table V",
    caption="Performance Metrics of Different Models under Different Vehicle Densities",
    densities=("low", "medium", "high"),
    agents=("ddqn", "dqfd", "bc-d3qn", "dueling-dqn", "sf-hldm"),
    values={
        "low": {
            "ddqn": _row(13.739, 0.509, 0.119, 0.489, 8.4, 5.1),
            "dqfd": _row(12.997, 0.588, 0.049, 0.591, 8.1, 5.2),
            "bc-d3qn": _row(15.154, 0.679, 0.040, 0.810, 5.2, 2.8),
            "dueling-dqn": _row(12.334, 1.776, 0.121, 0.357, 8.9, 4.5),
            "sf-hldm": _row(16.840, 0.394, 0.015, 1.135, 1.4, 1.1),
        },
        "medium": {
            "ddqn": _row(12.699, 0.515, 0.131, 0.377, 8.9, 5.3),
            "dqfd": _row(12.841, 0.641, 0.055, 0.534, 8.1, 5.8),
            "bc-d3qn": _row(13.993, 0.793, 0.054, 0.703, 6.6, 2.6),
            "dueling-dqn": _row(11.672, 2.066, 0.132, 0.291, 9.7, 4.0),
            "sf-hldm": _row(14.876, 0.461, 0.027, 0.991, 1.9, 1.0),
        },
        "high": {
            "ddqn": _row(10.533, 0.881, 0.166, 0.329, 9.5, 6.2),
            "dqfd": _row(10.587, 0.897, 0.083, 0.443, 9.3, 6.0),
            "bc-d3qn": _row(12.066, 0.980, 0.104, 0.517, 8.1, 2.5),
            "dueling-dqn": _row(9.002, 2.432, 0.174, 0.231, 10.8, 5.8),
            "sf-hldm": _row(13.449, 0.557, 0.081, 0.813, 2.2, 0.9),
        },
    },
)
"""Table V, "Performance Metrics of Different Models under Different Vehicle Densities": the
decision-making models at low (60), medium (100) and high (150) veh/km."""

TABLE_VI = DrivingTable(
    name="Table VI",
    caption="Performance Metrics of Different Models",
    densities=("medium",),
    agents=("sf-hldm-s", "sf-hldm-e", "sf-hldm"),
    values={
        "medium": {
            "sf-hldm-s": _row(14.866, 0.421, 0.022, 1.002, 2.2, 1.3),
            "sf-hldm-e": _row(13.799, 0.458, 0.045, 0.899, 2.5, 1.4),
            "sf-hldm": _row(15.440, 0.395, 0.015, 1.133, 1.8, 1.1),
        }
    },
)
"""Table VI (the ablation; captioned "Performance Metrics of Different Models" like Table IV):
SF-HLDM without situation awareness (-S) and without the evolutionary weight optimisation
(-E), Town 3 with 100 NPC vehicles (socialrow: medium density)."""


__all__ = [
    "AGENT_LABELS",
    "DRIVING_DIGITS",
    "DRIVING_METRICS",
    "INTENTION_DIGITS",
    "INTENTION_KINDS",
    "TABLE_III",
    "TABLE_IV",
    "TABLE_V",
    "TABLE_VI",
    "DrivingTable",
    "IntentionTable",
    "PaperScore",
]
