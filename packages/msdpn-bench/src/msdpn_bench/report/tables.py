"""The paper's tables (Table III's comparison, Tables I and II's ablations) as Markdown, CSV,
LaTeX (booktabs) and JSON, and :func:`write_table`, which writes all four.

Numbers are formatted like the paper: params and multiply-accumulates with one decimal and a
suffix (``47.4M``, ``30.0G``), RMSE in the dataset's unit, REL with three decimals, deltas in
percent with one decimal. The best value of each numeric column (lowest params, FLOPs, RMSE and
REL; highest deltas) is bold, judged on the value as printed so that ties are all bold; a column
whose values are all equal has no bold.

Where the rows were evaluated with the opt-in metric groups (``--metrics``), their columns follow:
the KITTI depth completion benchmark's RMSE, MAE (mm), iRMSE and iMAE (1/km); RMSE by band of
rows (far above, near above, on the laser's line, near below, far below); iBims-1's ε_acc and
ε_comp (px).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msdpn_bench.bands import BAND_NAMES
from msdpn_bench.metrics import SPREAD_KEYS, DepthMetrics
from msdpn_bench.model_cost import format_count

#: How the paper writes each input method.
INPUT_LABELS: dict[str, str] = {"rgb": "RGB", "proj-d": "RGB+proj-d", "ref-d": "RGB+ref-d"}


@dataclass(frozen=True)
class ResultRow:
    """One line of the comparison: a model, an input method and its metrics on one split.

    Attributes:
        input_method: ``"rgb"``, ``"proj-d"`` or ``"ref-d"``.
        method: the model as shown, e.g. ``"msdpn"`` or ``"msdpn (stages=1)"``.
        backbone: e.g. ``"2xRes-18"``.
        params: trainable and frozen parameters.
        macs: multiply-accumulates of one forward pass at ``input_size`` (the paper's "FLOPs").
        input_size: ``(H, W)`` pixels.
        metrics: the evaluation, units stated inside.
        info: anything else worth keeping in the JSON (checkpoint, run key, timings).
    """

    input_method: str
    method: str
    backbone: str
    params: int | None
    macs: int | None
    input_size: tuple[int, int]
    metrics: DepthMetrics
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class _Column:
    header: str
    value: Callable[[ResultRow], float | None]
    text: Callable[[float | None], str]
    better: str  # "low" or "high"
    metric: str = ""  # the DepthMetrics field, whose spread over seeds a cell shows
    key: str = ""  # an opt-in column's name in the CSV


def _fmt(digits: int) -> Callable[[float | None], str]:
    def text(value: float | None) -> str:
        if value is None or math.isnan(value):
            return "-"
        return f"{value:.{digits}f}"
    return text


def _columns(units: str) -> list[_Column]:
    rmse_digits = 0 if units == "mm" else 3
    return [
        _Column("Params", lambda r: r.params, format_count, "low"),
        _Column("FLOPs", lambda r: r.macs, format_count, "low"),
        _Column(f"RMSE [{units}]", lambda r: r.metrics.rmse, _fmt(rmse_digits), "low", "rmse"),
        _Column("REL", lambda r: r.metrics.rel, _fmt(3), "low", "rel"),
        _Column("δ1 [%]", lambda r: r.metrics.delta1, _fmt(1), "high", "delta1"),
        _Column("δ2 [%]", lambda r: r.metrics.delta2, _fmt(1), "high", "delta2"),
        _Column("δ3 [%]", lambda r: r.metrics.delta3, _fmt(1), "high", "delta3"),
    ]


#: How the tables write a band's name.
BAND_LABELS = {"far_above": "far above", "near_above": "near above", "line": "line", "near_below": "near below",
               "far_below": "far below"}


def _extra_columns(rows: Sequence[ResultRow], units: str) -> list[_Column]:
    """The columns of the opt-in metric groups that every row was evaluated with."""
    rmse_digits = 0 if units == "mm" else 3
    cols = []
    if rows and all(r.metrics.kitti_dc is not None for r in rows):
        for name, key, unit, digits in (("RMSE", "rmse", "mm", 1), ("MAE", "mae", "mm", 1),
                                        ("iRMSE", "irmse", "1/km", 2), ("iMAE", "imae", "1/km", 2)):
            cols.append(_Column(f"KITTI {name} [{unit}]", lambda r, key=key: getattr(r.metrics.kitti_dc, key),
                                _fmt(digits), "low", key=f"kitti_dc_{key}"))
    if rows and all(r.metrics.bands is not None for r in rows):
        for band in BAND_NAMES:
            cols.append(_Column(f"RMSE {BAND_LABELS[band]} [{units}]", lambda r, band=band: r.metrics.bands[band].rmse,
                                _fmt(rmse_digits), "low", key=f"rmse_{band}"))
    if rows and all(r.metrics.edges is not None for r in rows):
        cols += [_Column("ε_acc [px]", lambda r: r.metrics.edges.acc, _fmt(2), "low", key="eps_acc"),
                 _Column("ε_comp [px]", lambda r: r.metrics.edges.comp, _fmt(2), "low", key="eps_comp")]
    return cols


def _tex(s: str) -> str:
    """``s`` with LaTeX's special characters escaped."""
    return (s.replace("\\", r"\textbackslash{}").replace("_", r"\_").replace("%", r"\%")
            .replace("&", r"\&").replace("#", r"\#"))


class ComparisonTable:
    """Rows of one dataset and split, rendered in four formats.

    Rows are grouped by input method in the paper's order (RGB, proj-d, ref-d), keeping the
    given order of methods inside a group.

    Args:
        rows: the results; all must use the same RMSE unit.
        caption: a one-line caption (dataset, split, preset, input size).
    """

    def __init__(self, rows: Sequence[ResultRow], caption: str = "") -> None:
        units = {r.metrics.units for r in rows}
        if len(units) > 1:
            raise ValueError(f"rows mix RMSE units {sorted(units)}")
        self.units = units.pop() if units else "m"
        order = list(INPUT_LABELS)
        self.rows = sorted(rows, key=lambda r: order.index(r.input_method)
                           if r.input_method in order else len(order))
        self.caption = caption
        self.columns = _columns(self.units)
        #: The opt-in metric groups' columns, after the paper's (:func:`_extra_columns`).
        self.extra_columns = _extra_columns(self.rows, self.units)
        self.columns += self.extra_columns

    def _cells(self) -> list[list[tuple[str, bool]]]:
        """Per row, per numeric column: (text, is_best); a mean over seeds shows ``± std``,
        and the best is judged on the means as printed."""
        texts = [[c.text(c.value(r)) for c in self.columns] for r in self.rows]
        best: list[str | None] = []
        for j, col in enumerate(self.columns):
            values = [(col.value(r), texts[i][j]) for i, r in enumerate(self.rows)]
            values = [(v, t) for v, t in values if v is not None and not math.isnan(v)]
            if len(values) < 2 or len({t for _, t in values}) == 1:
                best.append(None)  # one row, or all equal: bold would single nothing out
                continue
            pick = min if col.better == "low" else max
            best.append(pick(values, key=lambda vt: vt[0])[1])
        return [[(self._spread(r, c, t), t == best[j]) for j, (c, t) in enumerate(zip(self.columns, row, strict=True))]
                for r, row in zip(self.rows, texts, strict=True)]

    @staticmethod
    def _spread(row: ResultRow, col: _Column, text: str) -> str:
        if not (col.metric and row.metrics.seeds):
            return text
        return f"{text} ± {col.text(row.metrics.std(col.metric))}"

    @property
    def label_headers(self) -> list[str]:
        """The titles of the three label columns (the ablation tables name theirs)."""
        return ["Input", "Method", "Backbone"]

    @property
    def headers(self) -> list[str]:
        """The column titles, as in the paper's Table III."""
        return self.label_headers + [c.header for c in self.columns]

    def _label_cells(self, row: ResultRow) -> list[str]:
        return [INPUT_LABELS.get(row.input_method, row.input_method), row.method, row.backbone or "-"]

    def latex_label_cells(self, row: ResultRow) -> list[str]:
        """The label cells of ``row`` in LaTeX; rows whose first cell repeats are grouped."""
        label = INPUT_LABELS.get(row.input_method, row.input_method)
        return [rf"\texttt{{{_tex(label)}}}", _tex(row.method), _tex(row.backbone or "-")]

    def to_markdown(self) -> str:
        """A GitHub Markdown table, best values in ``**bold**``, caption as a first line."""
        lines = [f"{self.caption}", ""] if self.caption else []
        lines.append("| " + " | ".join(self.headers) + " |")
        lines.append("|" + "|".join(["---"] * 3 + ["---:"] * len(self.columns)) + "|")
        for row, cells in zip(self.rows, self._cells(), strict=True):
            nums = [f"**{t}**" if b else t for t, b in cells]
            lines.append("| " + " | ".join(self._label_cells(row) + nums) + " |")
        return "\n".join(lines) + "\n"

    def to_csv(self) -> str:
        """Plain CSV with raw numbers (no rounding, no bold), one header line."""
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        seeded = any(r.metrics.seeds for r in self.rows)  # a mean over seeds: its spread too
        spread = [f"{key}_std" for key in SPREAD_KEYS] + ["seeds"] if seeded else []
        writer.writerow(["input", "method", "backbone", "params", "macs", "height", "width",
                         "rmse", "rmse_units", "rel", "delta1", "delta2", "delta3", "pixels",
                         "images", *spread, *(c.key for c in self.extra_columns)])
        for r in self.rows:
            m = r.metrics
            extra = [repr(m.std(key)) for key in SPREAD_KEYS] + [max(1, len(m.seeds))] if seeded else []
            writer.writerow([r.input_method, r.method, r.backbone, r.params, r.macs,
                             r.input_size[0], r.input_size[1], repr(m.rmse), m.units,
                             repr(m.rel), repr(m.delta1), repr(m.delta2), repr(m.delta3),
                             m.pixels, m.images, *extra, *(repr(c.value(r)) for c in self.extra_columns)])
        return out.getvalue()

    def to_latex(self) -> str:
        """A booktabs ``tabular`` shaped like the paper's Table III (needs ``\\usepackage{booktabs}``)."""
        header = self.label_headers + ["Params", "FLOPs", f"RMSE [{self.units}]",
                                       "REL", r"$\delta_{1}$ [\%]", r"$\delta_{2}$ [\%]", r"$\delta_{3}$ [\%]"]
        header += [re.sub(r"ε\\_(\w+)", r"$\\varepsilon_{\\mathrm{\1}}$", _tex(c.header)) for c in self.extra_columns]
        lines = [r"\begin{tabular}{lll" + "c" * (7 + len(self.extra_columns)) + "}", r"\toprule",
                 r" & & & & & \multicolumn{2}{c}{Error \textit{(lower is better)}}"
                 r" & \multicolumn{3}{c}{Accuracy \textit{(higher is better)}} \\"
                 r" \cmidrule(lr){6-7} \cmidrule(lr){8-10}",
                 " & ".join(header) + r" \\ \midrule"]
        previous = None
        for row, cells in zip(self.rows, self._cells(), strict=True):
            label, *rest = self.latex_label_cells(row)
            if previous is not None and label != previous:
                lines.append(r"\midrule")
            first = label if label != previous else ""
            previous = label
            nums = [rf"\textbf{{{_tex(t)}}}" if b else _tex(t) for t, b in cells]
            nums = [n.replace(" ± ", r" $\pm$ ") for n in nums]
            lines.append(" & ".join([first, *rest] + nums) + r" \\")
        lines += [r"\bottomrule", r"\end{tabular}"]
        body = "\n".join(lines)
        if self.caption:
            body = f"% {_tex(self.caption)}\n" + body
        return body + "\n"

    def to_json(self) -> str:
        """Every row with raw numbers, units stated, and which cells are best."""
        cells = self._cells()
        rows = []
        for r, row_cells in zip(self.rows, cells, strict=True):
            rows.append({
                "input": r.input_method, "method": r.method, "backbone": r.backbone,
                "params": r.params, "macs": r.macs, "input_size": list(r.input_size),
                "metrics": r.metrics.as_dict(),
                "best": [c.header for c, (_, b) in zip(self.columns, row_cells, strict=True) if b],
                **({"info": r.info} if r.info else {}),
            })
        return json.dumps({"caption": self.caption, "rmse_units": self.units, "rows": rows},
                          indent=2) + "\n"


#: The losses of Table I by their one name, the configuration's (``loss.kind``, what ``--set``
#: and ``--dry-run`` say), with the paper's symbol beside it: in captions, tables and the plan;
#: and as the paper typesets them, in LaTeX.
LOSS_LABELS = {"liao": "liao (L_r + L_c)", "l1": "l1 (L_r)"}
LOSS_LATEX = {"liao": r"$L_{r} + L_{c}$", "l1": r"$L_{r}$"}


class AblationTable(ComparisonTable):
    """The ablation rows in the paper's order and label columns; numbers as in Table III.

    Table I's labels are Loss, Input, Backbone; Table II's are Stages, Connection, Conv.
    (each row's ``info`` holds ``loss``, ``stages`` and ``csfa``).
    """

    def __init__(self, table: str, rows: Sequence[ResultRow], caption: str = "") -> None:
        super().__init__(rows, caption)
        self.table = table
        self.rows = list(rows)  # the paper's order, not grouped by input method

    @property
    def label_headers(self) -> list[str]:
        """The three label columns."""
        return ["Loss", "Input", "Backbone"] if self.table == "loss" else ["Stages", "Connection", "Conv."]

    def _label_cells(self, row: ResultRow) -> list[str]:
        info = row.info
        if self.table == "loss":
            return [LOSS_LABELS[info["loss"]], INPUT_LABELS[row.input_method], row.backbone]
        return [row.backbone, "✓" if info["csfa"] in ("connection", "conv") else "",
                "✓" if info["csfa"] == "conv" else ""]

    def latex_label_cells(self, row: ResultRow) -> list[str]:
        """The label cells in LaTeX: math for the losses, ``\\checkmark`` for CSFA parts."""
        info = row.info
        if self.table == "loss":
            return [LOSS_LATEX[info["loss"]], rf"\texttt{{{row.input_method}}}", row.backbone.replace("x", r"$\times$")]
        return [row.backbone.replace("x", r"$\times$"),
                r"\checkmark" if info["csfa"] in ("connection", "conv") else "",
                r"\checkmark" if info["csfa"] == "conv" else ""]


#: The formats :func:`write_table` writes, as file suffixes.
TABLE_FORMATS = ("md", "csv", "tex", "json")


def table_files(stem: str) -> tuple[str, ...]:
    """The file names :func:`write_table` gives a table called ``stem``."""
    return tuple(f"{stem}.{ext}" for ext in TABLE_FORMATS)


def write_table(table: ComparisonTable, folder: Path, stem: str) -> list[Path]:
    """Write ``table`` as ``<folder>/<stem>.{md,csv,tex,json}``; returns the paths."""
    texts = (table.to_markdown(), table.to_csv(), table.to_latex(), table.to_json())
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / name for name in table_files(stem)]
    for path, text in zip(paths, texts, strict=True):
        path.write_text(text)
    return paths
