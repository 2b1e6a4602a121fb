"""``spalp reproduce beyond``: tuned on tuning seeds, reported on held-out seeds, equal budgets."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from _helpers import assert_png
from spalp.cli import main
from spalp.experiments.beyond import (
    PROTOCOL,
    QUICK_PROTOCOL,
    Protocol,
    choose,
    heldout_specs,
    mostly_tied,
    only_rows,
    report,
    run_protocol,
    tuning_specs,
)

TINY = Protocol(
    variants={
        "alp-gmm": ("alp-gmm", {"fit_rate": 50}, {"max_history": [None, 300]}),
        "spalp": ("spalp", {"fit_rate": 50}, {"reward_bound": [-0.05, -0.3]}),
    },
    configs={"d2-linear-notl": {"dims": 2, "cubes_per_dim": 10, "growth": "linear",
                                "transfer": False}},
    tuning_seeds=(100, 101),
    heldout_seeds=(0, 1),
    episodes=600,
)  # fmt: skip


def test_every_variant_gets_the_same_tuning_budget():
    for protocol in (PROTOCOL, QUICK_PROTOCOL):
        sizes = {len(protocol.points(v)) for v in protocol.variants}
        assert len(sizes) == 1, sizes
    assert set(PROTOCOL.tuning_seeds).isdisjoint(PROTOCOL.heldout_seeds)
    assert PROTOCOL.tuning_seeds == tuple(range(100, 110))
    assert PROTOCOL.heldout_seeds == tuple(range(10))
    assert {"d2c20", "d3c8", "d2c20t4", "d2-linear-notl", "d3-sigmoid-tl"} <= set(PROTOCOL.configs)


def test_phases_never_mix_their_seeds():
    tuning = tuning_specs(TINY)
    assert {s.seed for s in tuning} == {100, 101}
    assert len(tuning) == 2 * 2 * 1 * 2  # variants x points x rows x seeds
    fake = [{"labels": s.labels, "final_mastered": float(i)} for i, s in enumerate(tuning)]
    chosen = choose(TINY, fake)  # the later specs score higher: the second point wins
    assert chosen[("alp-gmm", "d2-linear-notl")] == {"fit_rate": 50, "max_history": 300}
    assert chosen[("spalp", "d2-linear-notl")] == {"fit_rate": 50, "reward_bound": -0.3}
    held = heldout_specs(TINY, chosen)
    assert {s.seed for s in held} == {0, 1} and len(held) == 2 * 2


def test_protocol_runs_end_to_end(tmp_path):
    report = run_protocol(TINY, tmp_path, jobs=1, progress=False, command="test")
    text = report.read_text()
    assert "| d2-linear-notl | spalp |" in text and "p (Holm)" in text
    tuning_seeds = {json.loads(p.read_text())["seed"]
                    for p in (tmp_path / "tuning" / "runs").rglob("config.json")}  # fmt: skip
    heldout_seeds = {json.loads(p.read_text())["seed"]
                     for p in (tmp_path / "heldout" / "runs").rglob("config.json")}  # fmt: skip
    assert tuning_seeds == {100, 101} and heldout_seeds == {0, 1}
    again = run_protocol(TINY, tmp_path, jobs=1, progress=False, command="test")
    assert again.read_text() == text  # resumed: nothing redone, same report


def test_quick_command_line(tmp_path, capsys):
    out = tmp_path / "beyond"
    assert main(["reproduce", "beyond", "--quick", "--out", str(out), "--jobs", "2",
                 "--quiet"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "held-out comparison" in printed and (out / "beyond.md").is_file()
    text = (out / "beyond.md").read_text()
    # the held-out means table: mean ± SE per row and variant
    assert "| row | alp-gmm | spalp | spalp-ladder |" in text
    means = [line for line in text.splitlines() if line.startswith("| d2c20 |") and "±" in line]
    assert len(means) == 1 and means[0].count("±") == 3, means
    assert "exact permutation test" in text  # the ties section (no tied comparison here)
    figures = out / "figures"
    assert_png(figures / "curves.png")
    assert_png(figures / "alp_scale.png")
    alphas = sorted(p.name for p in figures.glob("alpha_*.png"))
    # one per SPALP variant and row: 2 rows x (spalp, spalp-ladder)
    assert len(alphas) == 4 and all(n.startswith(("alpha_d2-linear-notl", "alpha_d2c20"))
                                    for n in alphas), alphas  # fmt: skip
    assert "figures:" in printed


def test_alp_scale_needs_fit_logs(tmp_path):
    from spalp.plots import plot_alp_scale, plot_beyond

    with pytest.raises(ValueError, match="no run has a fit log"):
        plot_alp_scale([], tmp_path / "a.png")
    with pytest.raises(ValueError, match="no finished held-out run"):
        plot_beyond(tmp_path)


def test_rows_can_be_chosen_and_unknown_ones_are_refused():
    assert list(only_rows(PROTOCOL, ["d3c8", "d2c20"]).configs) == ["d3c8", "d2c20"]
    with pytest.raises(ValueError, match="unknown row"):
        only_rows(PROTOCOL, ["d9"])


def _heldout(values: dict[str, list[float]]) -> list[dict]:
    return [{"labels": {"env": "d2-linear-notl", "teacher": f"{v}-x"}, "final_mastered": x}
            for v, xs in values.items() for x in xs]  # fmt: skip


@pytest.mark.filterwarnings("ignore:Precision loss:RuntimeWarning")  # Welch on a constant group
def test_report_gives_means_and_the_exact_test_where_values_tie():
    chosen = {("alp-gmm", "d2-linear-notl"): {"fit_rate": 50, "max_history": 300},
              ("spalp", "d2-linear-notl"): {"fit_rate": 50, "reward_bound": -0.3}}  # fmt: skip
    spalp = [100.0] * 7 + [99.2, 98.4, 99.2]
    text = report(TINY, chosen, _heldout({"alp-gmm": [100.0] * 10, "spalp": spalp}), "test")
    se = np.std(spalp, ddof=1) / math.sqrt(10)
    assert "| row | alp-gmm | spalp |" in text
    assert f"| d2-linear-notl | 100.00 ± 0.00 | 99.68 ± {se:.2f} |" in text
    # the differences table as before, then the tied comparison: runs at 100 %, exact p
    assert "| d2-linear-notl | spalp | -0.32 | [" in text
    p = 2 * math.comb(17, 7) / math.comb(20, 10)  # the 3 lower values on one side
    assert f"| d2-linear-notl | spalp | -0.32 | 7/10 | 10/10 | {p:.3g} |" in text
    assert text.index("Held-out final % mastered") < text.index("Held out: variant minus")
    assert text.index("Significantly better") < text.index("exact permutation p")


def test_only_comparisons_where_most_values_tie_get_the_exact_test():
    assert mostly_tied([100.0] * 6, [100.0] * 4 + [90.0, 80.0])
    assert not mostly_tied([100.0] * 5, [100.0] * 5)  # all equal: nothing to test
    assert not mostly_tied([100.0] * 5, [90.0, 91.0, 92.0, 93.0, 94.0])  # half, not most
    chosen = {("alp-gmm", "d2-linear-notl"): {}, ("spalp", "d2-linear-notl"): {}}
    text = report(TINY, chosen, _heldout({"alp-gmm": [20.0, 21.0], "spalp": [19.0, 18.5]}), "t")
    assert text.rstrip().endswith("none.")
