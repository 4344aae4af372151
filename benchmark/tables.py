"""Tables of scores in the style of the paper's Table I: rows OKS, VDS, Vector; columns AP … ARl; three decimals."""

from __future__ import annotations

from typing import Any, Mapping

import pandas as pd

from pointer10k.protocol import STAT_KEYS

ROWS = {"OKS": "oks", "VDS": "vds", "Vector": "vector"}
DECIMALS = 3


def metrics_table(metrics: Mapping[str, Any]) -> pd.DataFrame:
    """The AP/AR stats of a metrics.json dict as a DataFrame (index OKS, VDS, Vector; columns STAT_KEYS)."""
    return pd.DataFrame([[float(metrics[key][stat]) for stat in STAT_KEYS] for key in ROWS.values()],
                        index=pd.Index(list(ROWS), name="metric"), columns=list(STAT_KEYS))


def _formatted(df: pd.DataFrame) -> pd.DataFrame:
    return df.map(lambda v: f"{v:.{DECIMALS}f}")


def table_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table, numbers right-aligned."""
    return markdown_cells(_formatted(df))


def markdown_cells(cells: pd.DataFrame) -> str:
    """A Markdown table of already formatted cells, the index as the first column, values right-aligned."""
    header = [cells.index.name or "", *cells.columns]
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * len(cells.columns)]
    lines += ["| " + " | ".join([str(name), *row]) + " |" for name, row in zip(cells.index, cells.values.tolist())]
    return "\n".join(lines) + "\n"


def table_csv(df: pd.DataFrame) -> str:
    return df.to_csv(float_format=f"%.{DECIMALS}f", lineterminator="\n")


def table_text(df: pd.DataFrame) -> str:
    """Plain aligned text for the terminal."""
    return _formatted(df).rename_axis(None).to_string() + "\n"


def errors_line(errors: Mapping[str, Any]) -> str:
    """The error summary in one line for people: median tip and angle errors, shares within 5°/10°, recall."""
    def value(key: str, fmt: str) -> str:
        return "n/a" if errors.get(key) is None else format(errors[key], fmt)

    return (f"matched at OKS >= 0.5: tip error median {value('tip_px_median', '.2f')} px "
            f"({value('tip_rel_median', '.1%')} of sqrt(area)), angle error median "
            f"{value('angle_deg_median', '.2f')} deg, within 5 deg {value('angle_within_5deg', '.1%')}, "
            f"within 10 deg {value('angle_within_10deg', '.1%')}; recall {value('recall_oks50', '.3f')}\n")
