"""Tables III–VI beside the paper: the transcription against the LaTeX, and the builders."""

from __future__ import annotations

import csv
import io
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rich.console import Console

from socialrow.evaluate import TABLE_COLUMNS
from socialrow.intention.evaluate import METRICS as INTENTION_METRICS
from socialrow.intention.evaluate import RunResult, Scores, SummaryRow, write_table
from socialrow.intention.train import MODEL_KINDS
from socialrow.report import paper
from socialrow.report.tables import (
    MISSING,
    ReportTable,
    Row,
    read_intention_summary,
    table_iii,
    table_iv,
    table_v,
    table_vi,
)

PAPER_TEX = Path(__file__).resolve().parents[3] / "shared" / "paper" / "sf-hldm-paper.tex"
"""The paper's LaTeX source beside the checkout (absent in a user's clone: the test skips)."""

METRICS = [m for m, _ in TABLE_COLUMNS]
TITLES = [t for _, t in TABLE_COLUMNS]


# --- the transcription ----------------------------------------------------------------------


def _tex_tables() -> list[str]:
    if not PAPER_TEX.exists():
        pytest.skip(f"{PAPER_TEX} is absent")
    text = PAPER_TEX.read_text(encoding="utf-8")
    return re.findall(r"\\begin\{table\*?\}(.*?)\\end\{table\*?\}", text, flags=re.S)


def _tex_rows(table: str) -> list[tuple[str, str, list[str]]]:
    """``(density, model, cells)`` of a tabular's body rows (density "" outside Table V)."""
    body = table.split(r"\midrule", 1)[1].split(r"\bottomrule", 1)[0]
    rows = []
    density = ""
    for line in body.splitlines():
        group = re.search(r"\\multirow\{\d+\}\{\*\}\{(\w+) Density\}", line)
        if group:
            density = group.group(1).lower()
            continue
        if "&" not in line:
            continue
        plain = re.sub(r"\\textbf\{([^{}]*)\}", r"\1", line).replace("$", "").replace("\\\\", "")
        cells = [c.strip() for c in plain.split("&")]
        if cells[0] == "":  # Table V: "& DDQN & …" under a density
            cells = cells[1:]
        rows.append((density, cells[0], cells[1:]))
    return rows


def test_tables_iv_v_vi_are_the_papers_numbers() -> None:
    tables = _tex_tables()
    # Tables I and II (state space, hyperparameters) come first in the paper.
    expected = {"Table IV": tables[3], "Table V": tables[4], "Table VI": tables[5]}
    transcribed = {"Table IV": paper.TABLE_IV, "Table V": paper.TABLE_V, "Table VI": paper.TABLE_VI}
    for name, tex in expected.items():
        ours = transcribed[name]
        assert ours.caption in tex
        rows = _tex_rows(tex)
        assert len(rows) == sum(len(ours.values[d]) for d in ours.densities)
        for density, model, cells in rows:
            agent = paper.AGENT_LABELS[model]
            values = ours.values[density or ours.densities[0]][agent]
            assert [values[m] for m in paper.DRIVING_METRICS] == [float(c) for c in cells], (
                name,
                density,
                model,
            )
            digits = [paper.DRIVING_DIGITS[m] for m in paper.DRIVING_METRICS]
            assert digits == [len(c.partition(".")[2]) for c in cells]  # printed precision
        order = list(dict.fromkeys(paper.AGENT_LABELS[model] for _, model, _ in rows))
        assert list(ours.agents) == order
        densities = [d for d in dict.fromkeys(d for d, _, _ in rows) if d]
        assert list(ours.densities) == (densities or ["medium"])


def test_table_iii_is_the_papers_numbers() -> None:
    tex = _tex_tables()[2]
    assert paper.TABLE_III.caption in tex
    rows = _tex_rows(tex)
    assert [paper.INTENTION_KINDS[model] for _, model, _ in rows] == list(paper.TABLE_III.models)
    for _, model, cells in rows:
        kind = paper.INTENTION_KINDS[model]
        for metric, cell in zip(("precision", "recall", "f1", "accuracy"), cells, strict=True):
            mean, spread = (float(x) for x in cell.split(r"\pm"))
            assert paper.TABLE_III.values[kind][metric] == paper.PaperScore(mean, spread)
    # spot checks, typed by hand from the PDF
    assert paper.TABLE_III.value("sta", "f1") == paper.PaperScore(92.3, 0.8)
    assert paper.TABLE_III.value("hmm-aio", "precision") == paper.PaperScore(79.4, 2.3)


def test_the_papers_densities_and_names() -> None:
    assert paper.TABLE_IV.densities == ("medium",)
    assert paper.TABLE_VI.densities == ("medium",)
    assert paper.TABLE_V.densities == ("low", "medium", "high")
    assert paper.TABLE_IV.value("medium", "sf-hldm", "avg_speed_mps") == 15.440
    assert paper.TABLE_V.value("medium", "sf-hldm", "avg_speed_mps") == 14.876
    assert paper.TABLE_IV.value("medium", "sf-hldm", "collisions") is None
    assert paper.TABLE_IV.value("high", "sf-hldm", "avg_speed_mps") is None
    assert set(paper.DRIVING_METRICS) < set(METRICS)
    assert set(paper.INTENTION_KINDS.values()) == set(MODEL_KINDS)
    assert all(set(v) == set(INTENTION_METRICS) for v in paper.TABLE_III.values.values())


# --- the builders ----------------------------------------------------------------------------


def _group(agent: str, density: str, base: float, n: int = 20) -> dict[str, Any]:
    """A summary row whose metric k has mean base + k and CI (k + 1) / 100."""
    row: dict[str, Any] = {"agent": agent, "density": density, "n": n}
    for k, metric in enumerate(METRICS):
        row[f"{metric}_mean"] = base + k
        row[f"{metric}_ci95"] = (k + 1) / 100
    return row


@pytest.fixture
def summary() -> list[dict[str, Any]]:
    """Groups as summary_rows gives them: medium has idm but no dqfd; high only sf-hldm."""
    rows = []
    for d, density in enumerate(("low", "medium")):
        for a, agent in enumerate(("idm", "ddqn", "bc-d3qn", "dueling-dqn", "sf-hldm")):
            rows.append(_group(agent, density, 10 * d + a))
        rows.append(_group("sf-hldm-s", density, 10 * d + 5))
    rows.append(_group("sf-hldm", "high", 30, n=5))
    rows[-1]["min_thw_s_mean"] = float("nan")  # never measured
    rows[-1]["lane_changes_ci95"] = None
    return rows


def _texts(table: ReportTable) -> list[list[str]]:
    return table.display_rows()


def test_table_iv_rows_columns_and_cells(summary: list[dict[str, Any]]) -> None:
    table = table_iv(summary)
    assert table.name == "Table IV" and table.slug == "table4"
    assert table.columns == ("agent", *TITLES, "n")
    assert [row.keys for row in table.rows] == [
        ("ddqn",),
        ("dqfd",),
        ("bc-d3qn",),
        ("dueling-dqn",),
        ("sf-hldm",),
        ("idm",),  # socialrow's extra agents after the paper's, in the summary's order
        ("sf-hldm-s",),
    ]
    # medium sf-hldm: base 14, metric k → 14 + k ± (k + 1) / 100
    assert _texts(table)[4] == [
        "sf-hldm",
        "14.00 ± 0.01 (paper 15.440)",
        "15.000 ± 0.020 (paper 0.395)",
        "16.000 ± 0.030 (paper 0.015)",
        "17.00 ± 0.04 (paper 1.133)",
        "18.00 ± 0.05 (paper 1.8)",
        "19.00 ± 0.06 (paper 1.1)",
        "20.00 ± 0.07 (paper –)",
        "20",
    ]
    # dqfd was not evaluated: socialrow's part is a dash, the paper's is there
    assert _texts(table)[1] == [
        "dqfd",
        "– (paper 12.844)",
        "– (paper 0.634)",
        "– (paper 0.053)",
        "– (paper 0.520)",
        "– (paper 8.2)",
        "– (paper 5.7)",
        "– (paper –)",
        MISSING,
    ]
    assert _texts(table)[5][1] == "10.00 ± 0.01 (paper –)"
    assert table.cell(["dueling-dqn"], "avg_abs_accel_mps2").paper == 2.154
    assert table.cell(["bc-d3qn"], "min_thw_s").mean == 12 + 3


def test_table_iv_given_agents_and_density(summary: list[dict[str, Any]]) -> None:
    table = table_iv(summary, agents=["sf-hldm", "nobody"], density="60")  # 60 veh/km = low
    assert [row.keys for row in table.rows] == [("sf-hldm",), ("nobody",)]
    assert table.title.endswith("low density")
    assert table.cell(["sf-hldm"], "avg_speed_mps").mean == 4
    assert table.cell(["sf-hldm"], "avg_speed_mps").paper == 15.440  # Table IV's own number
    assert all(cell.mean is None for cell in table.rows[1].cells)


def test_table_v_rows_columns_and_cells(summary: list[dict[str, Any]]) -> None:
    table = table_v(summary)
    assert table.slug == "table5"
    assert table.columns == ("density", "agent", *TITLES, "n")
    agents = ["ddqn", "dqfd", "bc-d3qn", "dueling-dqn", "sf-hldm", "idm", "sf-hldm-s"]
    assert [row.keys for row in table.rows] == [
        (density, agent) for density in ("low", "medium", "high") for agent in agents
    ]
    assert table.cell(["low", "sf-hldm"], "avg_speed_mps").paper == 16.840
    assert table.cell(["medium", "sf-hldm"], "avg_speed_mps").paper == 14.876
    assert table.cell(["high", "dueling-dqn"], "row_violations").paper == 10.8
    assert table.cell(["high", "idm"], "row_violations").paper is None
    high = _texts(table)[2 * len(agents) + 4]
    assert high == [
        "high",
        "sf-hldm",
        "30.00 ± 0.01 (paper 13.449)",
        "31.000 ± 0.020 (paper 0.557)",
        "32.000 ± 0.030 (paper 0.081)",
        "– (paper 0.813)",  # NaN mean
        "34.00 ± 0.05 (paper 2.2)",
        "35.00 (paper 0.9)",  # no CI
        "36.00 ± 0.07 (paper –)",
        "5",
    ]
    only = table_v(summary, agents=["idm"], densities=["medium"])
    assert [row.keys for row in only.rows] == [("medium", "idm")]


def test_table_vi_rows_columns_and_cells(summary: list[dict[str, Any]]) -> None:
    table = table_vi(summary)
    assert table.slug == "table6"
    assert table.columns == ("agent", *TITLES, "n")
    assert [row.keys for row in table.rows] == [("sf-hldm-s",), ("sf-hldm-e",), ("sf-hldm",)]
    assert _texts(table)[0][1] == "15.00 ± 0.01 (paper 14.866)"
    assert _texts(table)[1][1:3] == ["– (paper 13.799)", "– (paper 0.458)"]
    assert table.cell(["sf-hldm-e"], "avg_abs_yaw_rate_radps").paper == 0.045
    assert table.cell(["sf-hldm"], "lane_changes").paper == 1.1


def _intention_rows() -> list[SummaryRow]:
    return [
        SummaryRow("sta", 3, Scores(90.0, 91.04, 92.0, 93.0), Scores(1.0, 2.0, 3.0, 4.0)),
        SummaryRow("hmm-bf", 3, Scores(50.0, 51.0, 52.0, 53.0), Scores(0.5, 0.6, 0.7, 0.8)),
        SummaryRow("mlp", 1, Scores(60.0, 61.0, 62.0, 63.0), Scores(0.0, 0.0, 0.0, 0.0)),
    ]


def test_table_iii_rows_columns_and_cells() -> None:
    table = table_iii(_intention_rows())
    assert table.slug == "table3"
    assert table.columns == ("model", "Pr (%)", "Re (%)", "F1 (%)", "Acc (%)", "seeds")
    assert [row.keys[0] for row in table.rows] == [
        "hmm-bf",
        "hmm-aio",
        "lstm-rnn",
        "bi-lstm",
        "slowfast",
        "sta",
        "mlp",
    ]
    texts = _texts(table)
    assert texts[5] == [
        "sta",
        "90.0 ± 1.0 (paper 92.5 ± 2.0)",
        "91.0 ± 2.0 (paper 92.1 ± 1.5)",
        "92.0 ± 3.0 (paper 92.3 ± 0.8)",
        "93.0 ± 4.0 (paper 93.6 ± 0.8)",
        "3",
    ]
    assert texts[3] == [
        "bi-lstm",
        "– (paper 86.2 ± 1.0)",
        "– (paper 85.1 ± 1.5)",
        "– (paper 85.6 ± 1.2)",
        "– (paper 87.2 ± 0.9)",
        MISSING,
    ]
    assert texts[6][1] == "60.0 ± 0.0 (paper –)"


def test_table_iii_from_table3_csv(tmp_path: Path) -> None:
    # write_table summarises runs; fabricate two runs of one model
    runs = [
        RunResult("lstm-rnn", seed, Scores(80.0 + seed, 81.0, 82.0, 83.0), np.eye(3), 1.0, 2, 40)
        for seed in (0, 2)
    ]
    paths = write_table(runs, tmp_path)
    rows = read_intention_summary(paths["summary"])
    assert rows[0].model == "lstm-rnn" and rows[0].n_seeds == 2
    table = table_iii(rows)
    cell = table.cell(["lstm-rnn"], "precision")
    assert cell.mean == pytest.approx(81.0) and cell.spread == pytest.approx(1.41421, abs=1e-3)
    assert cell.paper == 82.0 and cell.paper_spread == 1.5


def test_markdown_csv_rich_html(summary: list[dict[str, Any]], tmp_path: Path) -> None:
    table = table_vi(summary)
    markdown = table.to_markdown().splitlines()
    assert markdown[0] == "**Table VI: SF-HLDM and its ablations, medium density**"
    assert markdown[2] == "| " + " | ".join(table.columns) + " |"
    assert markdown[4].startswith("| sf-hldm-s | 15.00 ± 0.01 (paper 14.866) | ")
    assert markdown[5].startswith("| sf-hldm-e | – (paper 13.799) | ")
    assert len([line for line in markdown if line.startswith("| sf-hldm")]) == 3

    records = list(csv.reader(io.StringIO(table.to_csv())))
    header = ["agent"] + [f"{m}_{part}" for m in METRICS for part in ("mean", "ci95", "paper")]
    assert records[0] == [*header, "n"]
    first = dict(zip(records[0], records[1], strict=True))
    assert first["agent"] == "sf-hldm-s"
    assert float(first["avg_speed_mps_mean"]) == 15.0
    assert float(first["avg_speed_mps_ci95"]) == 0.01
    assert float(first["avg_speed_mps_paper"]) == 14.866
    assert first["collisions_paper"] == "" and first["n"] == "20"
    missing = dict(zip(records[0], records[2], strict=True))
    assert missing["avg_speed_mps_mean"] == "" and missing["n"] == ""

    intention = list(csv.reader(io.StringIO(table_iii(_intention_rows()).to_csv())))
    assert intention[0][:5] == [
        "model",
        "precision_mean",
        "precision_std",
        "precision_paper",
        "precision_paper_std",
    ]
    assert intention[0][-1] == "n_seeds"

    rich_table = table.to_rich()
    assert rich_table.row_count == 3 and len(rich_table.columns) == len(table.columns)
    console = Console(record=True, width=300)
    console.print(rich_table)
    rendered = console.export_text()
    assert "paper 14.866" in rendered and "15.00 ± 0.01" in rendered

    cells = _html_cells(table.to_html())
    assert cells[0] == list(table.columns)
    assert cells[1][:2] == ["sf-hldm-s", "15.00 ± 0.01paper 14.866"]
    assert len(cells) == 4

    paths = table.write(tmp_path / "tables")
    assert paths["markdown"].read_text() == table.to_markdown()
    assert paths["csv"].read_text() == table.to_csv()


def _html_cells(fragment: str) -> list[list[str]]:
    """The text of each table row's cells."""

    class Cells(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.rows: list[list[str]] = []
            self.cell: list[str] | None = None

        def handle_starttag(self, tag: str, attrs: Any) -> None:
            if tag == "tr":
                self.rows.append([])
            elif tag in ("td", "th"):
                self.cell = []

        def handle_endtag(self, tag: str) -> None:
            if tag in ("td", "th") and self.cell is not None:
                self.rows[-1].append("".join(self.cell))
                self.cell = None

        def handle_data(self, data: str) -> None:
            if self.cell is not None:
                self.cell.append(data)

    parser = Cells()
    parser.feed(fragment)
    return parser.rows


def test_rows_must_fit_the_columns() -> None:
    table = table_iii([])
    wrong = Row(("a", "b"), table.rows[0].cells)
    with pytest.raises(ValueError, match="2 keys"):
        ReportTable("Table X", "t", ("model",), table.metrics, (wrong,))
