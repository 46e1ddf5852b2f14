"""The report's number and label formatting (markdown text of figures, no analysis)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from mjx_imitation.report.stats import _finite
from mjx_imitation.similarity import kinds as similarity_kinds

if TYPE_CHECKING:
    from mjx_imitation.report.analysis import Analysis, Group


def _ws_label(g: Group) -> str:
    if g.baseline:
        return "baseline"
    return f"control of w_S = {g.w_s:g}" if g.control else f"w_S = {g.w_s:g}"


def _f(x, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _p(p: float) -> str:
    return "n/a" if not math.isfinite(p) else f"{p:.2g}"


def _pm(stat: tuple[float, float, int], digits: int = 3) -> str:
    m, s, n = stat
    if n == 0:
        return "n/a"
    if n == 1 or not math.isfinite(s):
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def _final_text(a: Analysis) -> str:
    return f"the final via-points' trial (learning update {a.num_updates})"


def _not_finished(a: Analysis) -> str:
    return f"learning not finished: {a.completed} of {a.num_updates} updates, no final trial yet"


def _kind_label(kind: str) -> str:
    return similarity_kinds.label_of(kind)


def _kinds(a: Analysis) -> list:
    """The registered similarity kinds (similarity.KINDS, in its order) that the run measured:
    those whose fields metrics.json lists."""
    fields = set(a.doc.get("fields") or ())
    return [k for k in similarity_kinds.kinds_of() if k.field in fields and k.upright_field in fields]


def _gains(a: Analysis, groups, name: str) -> list[str]:
    return [f"{_ws_label(g)} {np.nanmean(g.values(name) - g.values('start_' + name)):+.3f}"
            if np.any(np.isfinite(g.values(name) - g.values("start_" + name))) else f"{_ws_label(g)} n/a"
            for g in groups]


def _fallen_text(g: Group) -> str:
    fell = _finite(g.values("fell"))
    return f"{int(np.sum(fell > 0))}/{fell.size}" if fell.size else "n/a"


def _md_table(head: list[str], rows: list[list[str]]) -> list[str]:
    return (["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            + ["| " + " | ".join(r) + " |" for r in rows])
