"""The paper's Tables III–VI rebuilt from socialrow's results, each cell beside the paper's value.

A :class:`ReportTable` has key columns (``density``, ``agent`` or ``model``), one column per
metric and a count column (``n``: episodes or seeds). A metric cell holds socialrow's mean and
spread (95 % CI half-width over episodes for Tables IV–VI, standard deviation over seeds for
Table III) and the paper's value, and reads ``11.76 ± 0.29 (paper 15.440)`` in Markdown and in
rich, as two lines in HTML. A cell socialrow has no number for reads ``–`` (en dash), as does
the paper's part where the paper has none (it reports no collisions). :meth:`ReportTable.to_csv`
is machine-readable instead: separate numeric columns ``<metric>_mean``,
``<metric>_ci95`` (``_std`` for Table III), ``<metric>_paper`` (and ``<metric>_paper_std``),
empty where missing.

Rows follow the paper's order (its models first), then the agents socialrow evaluated that the
paper does not have (``idm``, …) in the summary's order. Builders:

* :func:`table_iv` — all agents at medium density, against Table IV;
* :func:`table_v` — agents × low / medium / high, against Table V;
* :func:`table_vi` — SF-HLDM and its ablations -S and -E at medium density, against Table VI;
* :func:`table_iii` — the intention models (``socialrow intention evaluate``), against Table III.

The driving builders take :func:`socialrow.evaluate.summary_rows`' list of dicts (``agent``,
``density``, ``n``, ``<metric>_mean``, ``<metric>_ci95``; also as read back from
``summary.json``); :func:`table_iii` takes :class:`socialrow.intention.evaluate.SummaryRow`\\ s
(:func:`socialrow.intention.evaluate.summarize`, or :func:`read_intention_summary` of a
``table3.csv``).
"""

from __future__ import annotations

import csv
import html
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from socialrow.journal import atomic_write_text
from socialrow.report.paper import (
    DRIVING_DIGITS,
    INTENTION_DIGITS,
    TABLE_III,
    TABLE_IV,
    TABLE_V,
    TABLE_VI,
    DrivingTable,
)

if TYPE_CHECKING:
    import rich.table

    from socialrow.intention.evaluate import SummaryRow

MISSING = "–"
"""What a missing number reads as (en dash), as :func:`socialrow.evaluate.format_number`."""

DIGITS: dict[str, int] = {
    "avg_speed_mps": 2,
    "avg_abs_accel_mps2": 3,
    "avg_abs_yaw_rate_radps": 3,
    "min_thw_s": 2,
    "row_violations": 2,
    "lane_changes": 2,
    "collisions": 2,
}
"""Decimals of socialrow's mean ± CI per metric (counts per episode get two: 0.05 collisions
per episode is a result, 0.1 is not)."""

_NUMERALS = {"I": 1, "II": 2, "III": 3, "IV": 4, "V": 5, "VI": 6}
"""The paper's table numerals."""

INTENTION_TITLES: tuple[tuple[str, str], ...] = (
    ("precision", "Pr (%)"),
    ("recall", "Re (%)"),
    ("f1", "F1 (%)"),
    ("accuracy", "Acc (%)"),
)
"""Table III's metric keys (:data:`socialrow.intention.evaluate.METRICS`) and column titles."""


def _number(value: Any) -> float | None:
    """A finite float, or None for missing / non-finite / non-numeric values."""
    if value is None or isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _text(value: float | None, digits: int) -> str:
    return MISSING if value is None else f"{value:.{digits}f}"


def _csv_number(value: float | None) -> str:
    return "" if value is None else repr(value)


@dataclass(frozen=True)
class Cell:
    """One metric of one row: socialrow's mean ± spread and the paper's value."""

    mean: float | None = None
    """socialrow's mean (None: no number)."""
    spread: float | None = None
    """socialrow's ± (95 % CI half-width, or standard deviation over seeds)."""
    paper: float | None = None
    """The paper's value (None: the paper has none)."""
    paper_spread: float | None = None
    """The paper's ± where it prints one (Table III)."""
    digits: int = 2
    """Decimals of socialrow's numbers."""
    paper_digits: int = 3
    """Decimals of the paper's numbers, as the paper prints them."""

    @property
    def ours_text(self) -> str:
        """socialrow's part: ``11.76 ± 0.29``, ``11.76`` without a spread, ``–`` without a mean."""
        if self.mean is None:
            return MISSING
        if self.spread is None:
            return _text(self.mean, self.digits)
        return f"{_text(self.mean, self.digits)} ± {_text(self.spread, self.digits)}"

    @property
    def paper_text(self) -> str:
        """The paper's part: ``paper 15.440``, ``paper 77.2 ± 1.7`` or ``paper –``."""
        value = _text(self.paper, self.paper_digits)
        if self.paper is not None and self.paper_spread is not None:
            value += f" ± {_text(self.paper_spread, self.paper_digits)}"
        return f"paper {value}"

    @property
    def text(self) -> str:
        """Both parts in one line: ``11.76 ± 0.29 (paper 15.440)``."""
        return f"{self.ours_text} ({self.paper_text})"


@dataclass(frozen=True)
class Row:
    """One row: its key cells, one :class:`Cell` per metric, and its count."""

    keys: tuple[str, ...]
    """Values of the key columns (density and agent, or the model)."""
    cells: tuple[Cell, ...]
    """One per metric, in the table's metric order."""
    n: int | None = None
    """Episodes (Tables IV–VI) or seeds (Table III) behind socialrow's numbers."""


@dataclass(frozen=True)
class ReportTable:
    """A paper table rebuilt from socialrow's results, next to the paper's values."""

    name: str
    """The paper's table, e.g. ``"Table IV"``."""
    title: str
    """What the table shows (its caption)."""
    key_columns: tuple[str, ...]
    """Names of the key columns, e.g. ``("density", "agent")``."""
    metrics: tuple[tuple[str, str], ...]
    """``(metric key, column title)`` per metric column."""
    rows: tuple[Row, ...]
    spread: str = "ci95"
    """What socialrow's ± is, and its CSV suffix: ``ci95`` or ``std``."""
    count: str = "n"
    """Title of the count column (episodes or seeds)."""
    count_csv: str = "n"
    """Name of the count column in :meth:`to_csv` (``n`` as in ``summary.csv``, ``n_seeds`` as
    in ``table3.csv``)."""
    note: str = ""
    """One paragraph below the table (what the numbers are, where the paper's come from)."""

    def __post_init__(self) -> None:
        for row in self.rows:
            if len(row.keys) != len(self.key_columns) or len(row.cells) != len(self.metrics):
                raise ValueError(
                    f"{self.name}: row {row.keys} has {len(row.keys)} keys and "
                    f"{len(row.cells)} cells, the table {len(self.key_columns)} key columns "
                    f"and {len(self.metrics)} metrics"
                )

    @property
    def slug(self) -> str:
        """File stem of the table: ``table4`` for Table IV (``table-x`` for a name without a
        numeral of the paper's tables)."""
        numeral = self.name.split()[-1] if self.name.split() else ""
        number = _NUMERALS.get(numeral)
        return f"table{number}" if number is not None else "-".join(self.name.lower().split())

    @property
    def columns(self) -> tuple[str, ...]:
        """Column titles as displayed: key columns, metric titles, the count."""
        return (*self.key_columns, *(title for _, title in self.metrics), self.count)

    def display_rows(self) -> list[list[str]]:
        """Every row as display text, one string per :attr:`columns` entry."""
        return [
            [
                *row.keys,
                *(cell.text for cell in row.cells),
                MISSING if row.n is None else str(row.n),
            ]
            for row in self.rows
        ]

    def cell(self, keys: Sequence[str], metric: str) -> Cell:
        """The cell of the row with ``keys`` in the column of ``metric``.

        Raises:
            KeyError: no such row or metric.
        """
        index = [m for m, _ in self.metrics].index(metric)
        for row in self.rows:
            if row.keys == tuple(keys):
                return row.cells[index]
        raise KeyError(f"{self.name} has no row {tuple(keys)}")

    def to_markdown(self) -> str:
        """A Markdown section: the title in bold, the table, the note."""

        def line(cells: Iterable[str]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

        lines = [f"**{self.name}: {self.title}**", "", line(self.columns)]
        lines.append("|" + "---|" * len(self.columns))
        lines += [line(cells) for cells in self.display_rows()]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines) + "\n"

    def csv_header(self) -> list[str]:
        """Columns of :meth:`to_csv`: key columns, then per metric ``<metric>_mean``,
        ``<metric>_<spread>``, ``<metric>_paper`` (and ``<metric>_paper_std`` where the paper
        prints a ±), then the count (:attr:`count_csv`)."""
        with_paper_spread = self._paper_spreads()
        header = list(self.key_columns)
        for k, (metric, _) in enumerate(self.metrics):
            header += [f"{metric}_mean", f"{metric}_{self.spread}", f"{metric}_paper"]
            if with_paper_spread[k]:
                header.append(f"{metric}_paper_std")
        return [*header, self.count_csv]

    def to_csv(self) -> str:
        """Machine-readable: numbers in full precision, empty where missing (:meth:`csv_header`)."""
        with_paper_spread = self._paper_spreads()
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.csv_header())
        for row in self.rows:
            out = list(row.keys)
            for k, cell in enumerate(row.cells):
                out += [_csv_number(cell.mean), _csv_number(cell.spread), _csv_number(cell.paper)]
                if with_paper_spread[k]:
                    out.append(_csv_number(cell.paper_spread))
            writer.writerow([*out, "" if row.n is None else str(row.n)])
        return buffer.getvalue()

    def to_rich(self) -> rich.table.Table:
        """A :class:`rich.table.Table`: socialrow's mean ± spread over the paper's value (dim)."""
        from rich.table import Table
        from rich.text import Text

        table = Table(title=f"{self.name}: {self.title}", caption=self.note or None)
        for name in self.key_columns:
            table.add_column(name, no_wrap=True)
        for _, title in self.metrics:
            table.add_column(title, justify="right")
        table.add_column(self.count, justify="right")
        for row in self.rows:
            cells = [Text(key) for key in row.keys]
            for cell in row.cells:
                text = Text(cell.ours_text)
                text.append("\n")
                text.append(cell.paper_text, style="dim")
                cells.append(text)
            cells.append(Text(MISSING if row.n is None else str(row.n)))
            table.add_row(*cells)
        return table

    def to_html(self) -> str:
        """An HTML ``<table>`` fragment (escaped; no scripts or styles of its own): each metric
        cell has ``<span class="ours">`` and ``<span class="paper">``; a missing socialrow
        number gets ``class="missing"``."""
        parts = [
            f'<table class="paper-table" id="{html.escape(self.slug)}">',
            f"<caption><b>{html.escape(self.name)}</b>: {html.escape(self.title)}</caption>",
            "<thead><tr>",
            *(f'<th scope="col">{html.escape(c)}</th>' for c in self.columns),
            "</tr></thead>",
            "<tbody>",
        ]
        for row in self.rows:
            parts.append("<tr>")
            parts += [f'<th scope="row">{html.escape(key)}</th>' for key in row.keys]
            for cell in row.cells:
                missing = ' class="missing"' if cell.mean is None else ""
                parts.append(
                    f'<td{missing}><span class="ours">{html.escape(cell.ours_text)}</span>'
                    f'<span class="paper">{html.escape(cell.paper_text)}</span></td>'
                )
            parts.append(f"<td>{MISSING if row.n is None else row.n}</td>")
            parts.append("</tr>")
        parts.append("</tbody></table>")
        if self.note:
            parts.append(f'<p class="table-note">{html.escape(self.note)}</p>')
        return "\n".join(parts) + "\n"

    def write(self, directory: str | Path) -> dict[str, Path]:
        """Write ``<slug>.md`` and ``<slug>.csv`` atomically into ``directory``.

        Returns:
            The paths by format (``markdown``, ``csv``).
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"markdown": out / f"{self.slug}.md", "csv": out / f"{self.slug}.csv"}
        atomic_write_text(paths["markdown"], self.to_markdown())
        atomic_write_text(paths["csv"], self.to_csv())
        return paths

    def _paper_spreads(self) -> list[bool]:
        return [
            any(row.cells[k].paper_spread is not None for row in self.rows)
            for k in range(len(self.metrics))
        ]


def driving_columns() -> tuple[tuple[str, str], ...]:
    """The metric columns of Tables IV–VI: :data:`socialrow.evaluate.TABLE_COLUMNS`."""
    from socialrow.evaluate import TABLE_COLUMNS

    return TABLE_COLUMNS


def _density_key(density: Any) -> str:
    """A summary row's density as a preset name where it is one (``100`` → ``medium``)."""
    from socialrow.envs.densities import density_label

    number = _number(density)
    return density_label(number) if number is not None else str(density)


def _index(summary: Iterable[Mapping[str, Any]]) -> dict[tuple[str, str], Mapping[str, Any]]:
    """Summary rows by (density name, agent); the first of duplicates wins."""
    index: dict[tuple[str, str], Mapping[str, Any]] = {}
    for row in summary:
        index.setdefault((_density_key(row.get("density")), str(row.get("agent"))), row)
    return index


def _order(preferred: Sequence[str], seen: Iterable[str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys([*preferred, *seen]))


def _driving_table(
    summary: Sequence[Mapping[str, Any]],
    paper: DrivingTable,
    densities: Sequence[str],
    agents: Sequence[str],
    title: str,
    note: str,
    by_density: bool = False,
) -> ReportTable:
    columns = driving_columns()
    index = _index(summary)
    rows = []
    for density in densities:
        for agent in agents:
            found = index.get((density, agent), {})
            cells = tuple(
                Cell(
                    mean=_number(found.get(f"{metric}_mean")),
                    spread=_number(found.get(f"{metric}_ci95")),
                    paper=paper.value(density if by_density else paper.densities[0], agent, metric),
                    digits=DIGITS.get(metric, 2),
                    paper_digits=DRIVING_DIGITS.get(metric, 3),
                )
                for metric, _ in columns
            )
            n = _number(found.get("n"))
            keys = (density, agent) if by_density else (agent,)
            rows.append(Row(keys, cells, None if n is None else int(n)))
    return ReportTable(
        name=paper.name,
        title=title,
        key_columns=("density", "agent") if by_density else ("agent",),
        metrics=columns,
        rows=tuple(rows),
        spread="ci95",
        count="n",
        note=note,
    )


_DRIVING_NOTE = (
    "socialrow: mean ± 95 % CI half-width over n episodes; paper: the value printed in the "
    "paper's {name} (it reports no collisions; DulDQN is dueling-dqn). – = no number."
)


def _agents(
    summary: Sequence[Mapping[str, Any]],
    paper_agents: Sequence[str],
    agents: Sequence[str] | None,
    densities: Sequence[str],
) -> tuple[str, ...]:
    if agents is not None:
        return tuple(agents)
    wanted = set(densities)
    seen = [str(r.get("agent")) for r in summary if _density_key(r.get("density")) in wanted]
    return _order(paper_agents, seen)


def table_iv(
    summary: Sequence[Mapping[str, Any]],
    agents: Sequence[str] | None = None,
    density: str = "medium",
) -> ReportTable:
    """Table IV: every agent at one density (the paper's: medium, 100 veh/km), beside the
    paper's Table IV whatever ``density`` is.

    Args:
        summary: :func:`socialrow.evaluate.summary_rows`.
        agents: row order; None: the paper's models, then the summary's other agents at
            ``density``.
        density: the summary's density to show (a preset name or a number as text).
    """
    density = _density_key(density)
    return _driving_table(
        summary,
        TABLE_IV,
        (density,),
        _agents(summary, TABLE_IV.agents, agents, (density,)),
        f"Performance metrics of the models, {density} density",
        _DRIVING_NOTE.format(name="Table IV, Town 3 with 100 vehicles"),
    )


def table_v(
    summary: Sequence[Mapping[str, Any]],
    agents: Sequence[str] | None = None,
    densities: Sequence[str] = ("low", "medium", "high"),
) -> ReportTable:
    """Table V: agents × densities (the paper's: 60, 100 and 150 veh/km).

    Args:
        summary: :func:`socialrow.evaluate.summary_rows`.
        agents: row order within each density; None: the paper's models, then the summary's
            other agents.
        densities: the densities, in row order (preset names or numbers as text).
    """
    names = tuple(_density_key(d) for d in densities)
    return _driving_table(
        summary,
        TABLE_V,
        names,
        _agents(summary, TABLE_V.agents, agents, names),
        "Performance metrics of the models under different vehicle densities",
        _DRIVING_NOTE.format(name="Table V"),
        by_density=True,
    )


def table_vi(
    summary: Sequence[Mapping[str, Any]],
    agents: Sequence[str] = TABLE_VI.agents,
    density: str = "medium",
) -> ReportTable:
    """Table VI: SF-HLDM against its ablations -S (no situation awareness) and -E (no
    evolutionary weight optimisation), at one density (the paper's: medium, 100 veh/km),
    beside the paper's Table VI whatever ``density`` is.

    Args:
        summary: :func:`socialrow.evaluate.summary_rows`.
        agents: row order (the paper's: ``sf-hldm-s``, ``sf-hldm-e``, ``sf-hldm``).
        density: the summary's density to show.
    """
    density = _density_key(density)
    return _driving_table(
        summary,
        TABLE_VI,
        (density,),
        tuple(agents),
        f"SF-HLDM and its ablations, {density} density",
        _DRIVING_NOTE.format(name="Table VI, Town 3 with 100 NPC vehicles"),
    )


def table_iii(rows: Sequence[SummaryRow], models: Sequence[str] | None = None) -> ReportTable:
    """Table III: the intention models' precision, recall, F1 and accuracy [%].

    Args:
        rows: :func:`socialrow.intention.evaluate.summarize` of ``socialrow intention
            evaluate``'s runs (or :func:`read_intention_summary` of its ``table3.csv``).
        models: row order (model kinds); None: the paper's, then the others in ``rows``' order.
    """
    by_model: dict[str, SummaryRow] = {}
    for row in rows:
        by_model.setdefault(row.model, row)
    order = tuple(models) if models is not None else _order(TABLE_III.models, by_model)
    out = []
    for model in order:
        found = by_model.get(model)
        cells = []
        for metric, _ in INTENTION_TITLES:
            paper = TABLE_III.value(model, metric)
            cells.append(
                Cell(
                    mean=None if found is None else _number(getattr(found.mean, metric)),
                    spread=None if found is None else _number(getattr(found.std, metric)),
                    paper=None if paper is None else paper.mean,
                    paper_spread=None if paper is None else paper.spread,
                    digits=1,
                    paper_digits=INTENTION_DIGITS,
                )
            )
        out.append(Row((model,), tuple(cells), None if found is None else found.n_seeds))
    return ReportTable(
        name=TABLE_III.name,
        title="Driving intention recognition (macro averages, %)",
        key_columns=("model",),
        metrics=INTENTION_TITLES,
        rows=tuple(out),
        spread="std",
        count="seeds",
        count_csv="n_seeds",
        note=(
            "socialrow: mean ± standard deviation over seeds of the held-out test scores; "
            "paper: the value printed in the paper's Table III (its 'Our proposed' is sta, "
            "S-TA). – = no number."
        ),
    )


def read_intention_summary(path: str | Path) -> list[SummaryRow]:
    """The rows of a ``table3.csv`` written by ``socialrow intention evaluate``
    (:func:`socialrow.intention.evaluate.write_table`)."""
    from socialrow.intention.evaluate import METRICS, Scores, SummaryRow

    with Path(path).open(newline="", encoding="utf-8") as fh:
        records = list(csv.DictReader(fh))
    return [
        SummaryRow(
            model=record["model"],
            n_seeds=int(record["n_seeds"]),
            mean=Scores(*(float(record[f"{m}_mean"]) for m in METRICS)),
            std=Scores(*(float(record[f"{m}_std"]) for m in METRICS)),
        )
        for record in records
    ]


__all__ = [
    "DIGITS",
    "INTENTION_TITLES",
    "MISSING",
    "Cell",
    "ReportTable",
    "Row",
    "driving_columns",
    "read_intention_summary",
    "table_iii",
    "table_iv",
    "table_v",
    "table_vi",
]
