"""The records and formats every part of the report reads and writes.

The report's records (:class:`ClaimResult`, :class:`FigureAnalysis`, :class:`Interval`...), the
number formats of its tables, the verdict marks, and :func:`section_file`, the reader of an
experiment's own ``OUT/NAME/section.md``: shared by :mod:`abshape.experiments.report` (the
tabular figures) and the report parts of the other experiments
(:meth:`abshape.experiments.protocol.Experiment.report_part`).
"""

from __future__ import annotations

import dataclasses
import json
import posixpath
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from abshape.core import AbshapeError
from abshape.experiments.experiment_config import ClaimSpec
from abshape.experiments.summary import CurveSummary, as_curve_summaries

VERDICT_MARK = {"reproduced": "✅ reproduced", "partly reproduced": "🟡 partly reproduced",
                "not reproduced": "❌ not reproduced", "inconclusive": "❔ inconclusive",
                "holds": "✅ holds", "does not hold": "❌ does not hold"}


# ------------------------------------------------------------------ the records the report reads
class Interval(NamedTuple):
    """An estimate and its 95% CI; None is "never" (an IQM that is not reached).

    Read from the dicts of :func:`abshape.experiments.stats.iqm_ci` (:meth:`of_iqm`) and
    :func:`~abshape.experiments.stats.probability_of_improvement_ci` (:meth:`of_poi`).
    """

    value: float | None
    low: float | None
    high: float | None

    @classmethod
    def of_iqm(cls, d: Mapping[str, Any]) -> Interval:
        """From ``{"iqm", "ci_low", "ci_high"}``."""
        return cls(d["iqm"], d["ci_low"], d["ci_high"])

    @classmethod
    def of_poi(cls, d: Mapping[str, Any]) -> Interval:
        """From ``{"p", "ci_low", "ci_high"}``."""
        return cls(d["p"], d["ci_low"], d["ci_high"])


class MeanStd(NamedTuple):
    """Mean and (population) standard deviation of the reached values; None: no value."""

    mean: float | None
    std: float | None

    @classmethod
    def of(cls, d: Mapping[str, Any]) -> MeanStd:
        """From :func:`abshape.experiments.stats.mean_std`'s ``{"mean", "std", "n"}``."""
        return cls(d["mean"], d["std"])


@dataclass(frozen=True)
class ClaimResult:
    """One decided claim of ``analysis.json``: the claim, its verdict and the measured text.

    Attributes:
        claim: the claim as the config states it.
        verdict: one of the keys of :data:`VERDICT_MARK`.
        measured: what the check measured (:mod:`abshape.experiments.verdicts`).
    """

    claim: ClaimSpec
    verdict: str
    measured: str

    @property
    def text(self) -> str:
        """The claim's text."""
        return self.claim.text

    @property
    def mark(self) -> str:
        """The verdict with its mark (``✅ reproduced``...)."""
        return VERDICT_MARK[self.verdict]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ClaimResult:
        """Read one entry of ``analysis.json``'s ``claims``.

        Raises:
            AbshapeError: for an unknown verdict or a malformed claim.
        """
        keys = set(d)
        if (d.get("verdict") not in VERDICT_MARK or not isinstance(d.get("measured"), str)
                or not {"text", "check", "curves"} <= keys
                or not keys <= {"text", "check", "curves", "episodes", "verdict", "measured"}):
            raise AbshapeError(f"not a decided claim of analysis.json: {dict(d)!r}; recompute it "
                               "with abshape reproduce")
        # written by the pipeline from a validated ClaimSpec: read back as it was written
        spec = ClaimSpec(text=str(d["text"]), check=str(d["check"]),
                         curves=tuple(str(c) for c in d["curves"]), episodes=d.get("episodes"))
        return cls(spec, d["verdict"], d["measured"])

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (the claim's keys, then ``verdict`` and ``measured``)."""
        return {**self.claim.to_dict(), "verdict": self.verdict, "measured": self.measured}


@dataclass(frozen=True)
class Comparison:
    """One probability of improvement of ``analysis.json``: P(a faster than b) and its CI."""

    a: str
    b: str
    p_a_faster: float
    ci_low: float
    ci_high: float


@dataclass(frozen=True)
class FigureAnalysis:
    """A figure's ``analysis.json`` (:func:`abshape.experiments.summary.summarize_figure`).

    Attributes:
        figure: the figure's name.
        title: its title.
        config_hash: the config's content hash.
        runs: runs per curve.
        optimal_expected_length: the optimum E[min(τ, T)].
        comparisons: every pair of curves.
        claims: every claim, decided.
    """

    figure: str
    title: str
    config_hash: str
    runs: int
    optimal_expected_length: float
    comparisons: tuple[Comparison, ...]
    claims: tuple[ClaimResult, ...]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FigureAnalysis:
        """Read ``analysis.json`` back.

        Raises:
            AbshapeError: naming the missing or unknown keys.
        """
        check_fields(cls, [d], "an analysis.json")
        check_fields(Comparison, d["comparisons"], "a comparison of analysis.json")
        return cls(figure=d["figure"], title=d["title"], config_hash=d["config_hash"],
                   runs=d["runs"], optimal_expected_length=d["optimal_expected_length"],
                   comparisons=tuple(Comparison(**r) for r in d["comparisons"]),
                   claims=tuple(ClaimResult.from_dict(c) for c in d["claims"]))

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``analysis.json``, in its key order."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["comparisons"] = [dataclasses.asdict(c) for c in self.comparisons]
        out["claims"] = [c.to_dict() for c in self.claims]
        return out


def check_fields(cls: type, objs: Sequence[Any], where: str, extra_ok: bool = False) -> None:
    """Refuse JSON objects that lack a field of the dataclass ``cls``.

    Unless ``extra_ok``, a key that is no field is refused too.
    """
    names = {f.name for f in dataclasses.fields(cls)}
    for obj in objs:
        keys = set(obj) if isinstance(obj, Mapping) else set()
        missing, unknown = sorted(names - keys), sorted(keys - names)
        if not isinstance(obj, Mapping) or missing or (unknown and not extra_ok):
            raise AbshapeError(f"not {where}: missing keys {missing}, unknown {unknown}; "
                               "recompute it with abshape reproduce")


class FigureResults(NamedTuple):
    """What a tabular figure's folder holds for the report: its curves and its analysis."""

    curves: dict[str, CurveSummary]
    analysis: FigureAnalysis


def load_figure(fig_dir: str | Path) -> FigureResults | None:
    """``FIG/summary.json`` and ``FIG/analysis.json`` as typed records; None when either is absent.

    Raises:
        AbshapeError: for a file of another shape (a key missing, unknown or misspelt).
    """
    fig_dir = Path(fig_dir)
    s, a = fig_dir / "summary.json", fig_dir / "analysis.json"
    if not (s.exists() and a.exists()):
        return None
    return FigureResults(as_curve_summaries(json.loads(s.read_text())),
                         FigureAnalysis.from_dict(json.loads(a.read_text())))


def fmt_num(x: Any, digits: int = 0) -> str:
    """A number for a table; None is "never".

    Example:
        >>> fmt_num(12.345, 1), fmt_num(None)
        ('12.3', 'never')
    """
    if x is None:
        return "never"
    return f"{float(x):.{digits}f}"


def fmt_iqm(r: Interval | Mapping[str, Any]) -> str:
    """``IQM [low, high]`` of an :class:`Interval` or of :func:`~abshape.experiments.stats.iqm_ci`.

    Example:
        >>> fmt_iqm({"iqm": 310.0, "ci_low": 250.0, "ci_high": None})
        '310 [250, never]'
    """
    iv = r if isinstance(r, Interval) else Interval.of_iqm(r)
    if iv.value is None:
        return "never"
    return f"{fmt_num(iv.value)} [{fmt_num(iv.low)}, {fmt_num(iv.high)}]"


def mean_std_text(r: MeanStd | Mapping[str, Any], digits: int = 0) -> str:
    """``mean ± std`` of a :class:`MeanStd` or of :func:`~abshape.experiments.stats.mean_std`.

    Example:
        >>> mean_std_text({"mean": 2.0, "std": 0.5, "n": 2}, 1), mean_std_text(MeanStd(None, None))
        ('2.0 ± 0.5', '-')
    """
    ms = r if isinstance(r, MeanStd) else MeanStd.of(r)
    if ms.mean is None or ms.std is None:
        return "-"
    return f"{ms.mean:.{digits}f} ± {ms.std:.{digits}f}"


_IMAGE = re.compile(r"(!\[[^\]]*\]\()([^)\s]+)((?:\s+\"[^\"]*\")?\))")


def _relative_to_report(name: str, target: str) -> str:
    """An image path relative to ``OUT/NAME``, made relative to ``OUT``.

    URLs, anchors and absolute paths are left as they are.
    """
    if re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", target) or target.startswith(("/", "#")):
        return target
    return posixpath.normpath(posixpath.join(name, target))


def section_file(out: Path, name: str) -> list[str] | None:
    r"""The lines of ``OUT/NAME/section.md``, images relative to the report; None if absent.

    An experiment that writes its own section (``scaling``, ``envs``) gives its markdown there,
    its images relative to ``OUT/NAME``, in the report's markdown subset
    (:func:`~abshape.experiments.report_html.markdown_to_html`: an image on a line of its own
    is inlined in the HTML).

    Example:
        >>> import tempfile
        >>> out = Path(tempfile.mkdtemp()); (out / "scaling").mkdir()
        >>> _ = (out / "scaling" / "section.md").write_text("## S\n\n![curves](plot.png)\n")
        >>> section_file(out, "scaling")
        ['## S', '', '![curves](scaling/plot.png)']
    """
    path = out / name / "section.md"
    if not path.is_file():
        return None
    text = path.read_text(encoding="utf-8")
    text = _IMAGE.sub(lambda m: m.group(1) + _relative_to_report(name, m.group(2)) + m.group(3),
                      text)
    return text.rstrip().splitlines()


extra_section = section_file
"""The former name of :func:`section_file`."""

