"""A campaign's report: `DIR/report.md` and its figures, drawn from the two Parquet files.

* success rate per policy and family with Wilson 95% intervals (`success.png`);
* paired differences against the campaign's first policy, over the missions both ran: success
  (with the discordant missions and a sign test) and tasks completed (`paired.png`);
* calibration per table set of the networks' prediction the outcome can confirm: an attempt is
  made by a robot that holds the task, so its outcome tests P(H=Yes | C=Yes, evidence), the
  `p_success` of its record, not the bid P(C=Yes, H=Yes | evidence) it was awarded with (that is
  a joint probability, smaller by P(C=Yes | A, B, D)); reliability diagram (`reliability.png`),
  Brier score, log loss and expected calibration error. The bids' numbers are shown beside,
  to show the difference.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from bnmrta.evaluation.campaign import PolicySpec
from bnmrta.evaluation.metrics import calibration, paired_difference, success_table
from bnmrta.io.files import write_atomic


def _figure(width: float = 7.0, height: float = 4.0) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=110)


def _png(fig: Any) -> bytes:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def policy_order(out: Path, missions: pd.DataFrame) -> list[str]:
    """The campaign's policies in the order its file lists them."""
    meta = out / "campaign.json"
    if meta.exists():
        spec = json.loads(meta.read_text())["campaign"]
        ids = [PolicySpec.model_validate(p).id for p in spec["policies"]]
        return [i for i in ids if i in set(missions["policy"])]
    return sorted(set(missions["policy"]))


def success_rows(missions: pd.DataFrame, order: list[str]) -> list[dict[str, Any]]:
    """Per family and policy: success with its interval, and the means of the other measures."""
    rows = []
    for family, fm in missions.groupby("family", sort=True):
        for pol in order:
            m = fm[fm["policy"] == pol]
            if m.empty:
                continue
            ok = m[m["error"].isna()]
            k, n, rate, lo, hi = success_table(list(ok["success"]))
            done = ok["completed"] / ok["tasks"]
            rows.append({"family": family, "policy": pol, "n": n, "successes": k,
                         "rate": rate, "low": lo, "high": hi,
                         "completed": float(done.mean()) if n else math.nan,
                         "makespan": float(ok["makespan"].median()) if n else math.nan,
                         "distance": float(ok["distance"].mean()) if n else math.nan,
                         "processes": float(ok["mrta_processes"].mean()) if n else math.nan,
                         "reallocations": float(ok["reallocations"].mean()) if n else math.nan,
                         "failures": float(ok["task_failures"].mean()) if n else math.nan,
                         "errors": int(m["error"].notna().sum())})
    return rows


def paired_rows(missions: pd.DataFrame, order: list[str]) -> list[dict[str, Any]]:
    """Every policy against the first, per family, over the missions both ran without error."""
    rows: list[dict[str, Any]] = []
    if len(order) < 2:
        return rows
    ref = order[0]
    ok = missions[missions["error"].isna()].copy()
    ok["done"] = ok["completed"] / ok["tasks"]
    for family, fm in ok.groupby("family", sort=True):
        base = fm[fm["policy"] == ref].set_index(["cell", "seed"])
        for pol in order[1:]:
            other = fm[fm["policy"] == pol].set_index(["cell", "seed"])
            both = base.merge(other, how="inner", left_index=True, right_index=True,
                              suffixes=("_a", "_b"))
            for measure in ("success", "done"):
                pair = both[[f"{measure}_a", f"{measure}_b"]].dropna().astype(float)
                d = paired_difference(pair[f"{measure}_b"], pair[f"{measure}_a"],
                                      binary=measure == "success")
                rows.append({"family": family, "policy": pol, "reference": ref,
                             "measure": measure, "n": d.n, "mean": d.mean, "low": d.low,
                             "high": d.high, "wins": d.a_only, "losses": d.b_only,
                             "p": d.p_value})
    return rows


def calibration_rows(attempts: pd.DataFrame) -> list[dict[str, Any]]:
    """Per table set (networks policies only), against what really happened (`true_outcome`):
    calibration of p_success and of the bid, over every attempt and over the attempts that got
    under way (not refused the instant they started, as a re-award livelock's are)."""
    rows = []
    nets = attempts[(attempts["rates"] == "networks") & attempts["p_success"].notna()]
    for tables, ta in nets.groupby("tables", sort=True):
        for subset, part in (("all", ta), ("under way", ta[ta["ended"] > ta["started"]])):
            if part.empty:
                continue
            truth = part["true_outcome"].astype(float)
            c = calibration(part["p_success"], truth)
            bids = part[part["predicted"].notna()]
            b = calibration(bids["predicted"], bids["true_outcome"].astype(float))
            rows.append({"tables": tables, "subset": subset, "calibration": c, "bid": b})
    return rows


def _success_png(rows: list[dict[str, Any]]) -> bytes:
    families = sorted({r["family"] for r in rows})
    fig = _figure(4.2 * max(1, len(families)), 3.8)
    for i, fam in enumerate(families):
        ax = fig.add_subplot(1, len(families), i + 1)
        rs = [r for r in rows if r["family"] == fam]
        ys = range(len(rs))
        ax.errorbar([r["rate"] for r in rs], list(ys),
                    xerr=[[r["rate"] - r["low"] for r in rs], [r["high"] - r["rate"] for r in rs]],
                    fmt="o", capsize=4)
        ax.set_yticks(list(ys), [f"{r['policy']} (n={r['n']})" for r in rs], fontsize=7)
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        ax.set_xlabel("mission success rate (95% Wilson)")
        ax.set_title(fam, fontsize=9)
        ax.grid(True, axis="x", alpha=0.3)
    return _png(fig)


def _paired_png(rows: list[dict[str, Any]]) -> bytes:
    sel = [r for r in rows if r["measure"] == "success"]
    families = sorted({r["family"] for r in sel})
    fig = _figure(4.2 * max(1, len(families)), 3.4)
    for i, fam in enumerate(families):
        ax = fig.add_subplot(1, len(families), i + 1)
        rs = [r for r in sel if r["family"] == fam]
        ys = range(len(rs))
        ax.errorbar([r["mean"] for r in rs], list(ys),
                    xerr=[[r["mean"] - r["low"] for r in rs], [r["high"] - r["mean"] for r in rs]],
                    fmt="s", capsize=4, color="tab:purple")
        ax.axvline(0.0, color="grey", linewidth=1)
        ax.set_yticks(list(ys), [r["policy"] for r in rs], fontsize=7)
        ax.invert_yaxis()
        ref = rs[0]["reference"] if rs else ""
        ax.set_xlabel(f"success minus {ref}'s (paired, 95% t)", fontsize=8)
        ax.set_title(fam, fontsize=9)
        ax.grid(True, axis="x", alpha=0.3)
    return _png(fig)


def _reliability_png(rows: list[dict[str, Any]]) -> bytes:
    rows = [r for r in rows if r["subset"] == "all"]
    fig = _figure(4.6 * max(1, len(rows)), 4.4)
    for i, row in enumerate(rows):
        ax = fig.add_subplot(1, len(rows), i + 1)
        ax.plot([0, 1], [0, 1], color="grey", linestyle="--", linewidth=1, label="perfect")
        for what, colour, label in (("calibration", "tab:blue", "P(H=Yes | C=Yes, evidence)"),
                                    ("bid", "tab:orange", "the bid, P(C=Yes, H=Yes | ev.)")):
            c = row[what]
            pts = [(p, o, n) for p, o, n in zip(c.bin_predicted, c.bin_observed, c.bin_count,
                                                strict=True) if n > 0]
            if pts:
                ax.plot([p for p, _, _ in pts], [o for _, o, _ in pts], marker="o",
                        color=colour, label=label)
                if what == "calibration":      # how many attempts each bin holds
                    for p, o, n in pts:
                        ax.annotate(str(n), (p, o), textcoords="offset points",
                                    xytext=(4, -10), fontsize=6, color=colour)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("predicted")
        ax.set_ylabel("observed success")
        c = row["calibration"]
        ax.set_title(f"{row['tables']}: n={c.n}, ECE {c.ece:.3f}", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(True, alpha=0.3)
    return _png(fig)


def _f(x: float, digits: int = 3) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def write_campaign_report(out: Path) -> Path:
    """Write `out/report.md` and its PNGs from the campaign's Parquet files."""
    missions = pd.read_parquet(out / "missions.parquet")
    attempts = pd.read_parquet(out / "attempts.parquet")
    order = policy_order(out, missions)
    srows = success_rows(missions, order)
    prows = paired_rows(missions, order)
    crows = calibration_rows(attempts)
    name = str(missions["campaign"].iloc[0]) if len(missions) else out.name
    lines = [f"# Campaign {name}", "",
             f"{len(missions)} runs ({missions[['cell', 'seed']].drop_duplicates().shape[0]} "
             f"missions x {len(order)} policies), {len(attempts)} attempts; "
             f"{int(missions['error'].notna().sum())} runs failed with an error "
             "(`missions.parquet`, column `error`).", "",
             "## Mission success per policy", "",
             "![success rate per policy](success.png)", "",
             "| family | policy | missions | success | 95% interval | tasks done | makespan "
             "(median s) | distance (in) | MRTA processes | re-allocations | failed "
             "attempts | errors |",
             "|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in srows:
        lines.append(f"| {r['family']} | {r['policy']} | {r['n']} | {_f(r['rate'])} | "
                     f"{_f(r['low'])}-{_f(r['high'])} | {_f(r['completed'])} | "
                     f"{_f(r['makespan'], 1)} | {_f(r['distance'], 0)} | "
                     f"{_f(r['processes'], 1)} | {_f(r['reallocations'], 2)} | "
                     f"{_f(r['failures'], 2)} | {r['errors']} |")
    if prows:
        lines += ["", f"## Paired differences against {order[0]}", "",
                  "The same missions and random streams under both policies; the mean of the "
                  "per-mission differences with a 95% t interval; for success also the missions "
                  "only one of the two completed and a sign test.", "",
                  "![paired differences](paired.png)", "",
                  "| family | policy | measure | missions | difference | 95% interval | "
                  "better / worse | p |", "|---|---|---|---:|---:|---|---|---:|"]
        for r in prows:
            measure = "success" if r["measure"] == "success" else "share of tasks done"
            wl = f"{r['wins']} / {r['losses']}" if r["measure"] == "success" else "-"
            lines.append(f"| {r['family']} | {r['policy']} | {measure} | {r['n']} | "
                         f"{r['mean']:+.3f} | {r['low']:+.3f} to {r['high']:+.3f} | {wl} | "
                         f"{_f(r['p'], 3)} |")
    lines += ["", "## Calibration per table set", ""]
    if crows:
        lines += ["What an attempt's outcome can confirm is P(H=Yes | C=Yes, evidence): the robot "
                  "already holds the task (C=Yes), so the record's `p_success` is what is "
                  "calibrated, against what really happened (`true_outcome`, the world's "
                  "account: a look that missed a target that was there is a failure). The bid "
                  "it was awarded with, P(C=Yes, H=Yes | evidence), is shown for contrast: it "
                  "also prices the chance of taking the task at all, so it sits below the "
                  "observed rate by construction. *under way*: without the attempts refused the "
                  "instant they started (a planner finding no path, re-awarded again and "
                  "again: a livelock's, not the task's, outcome).", "",
                  "![reliability diagram](reliability.png)", "",
                  "| table set | attempts | n | mean predicted | observed | Brier | log loss | "
                  "ECE | bid: mean | bid: Brier | bid: ECE |",
                  "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in crows:
            c, b = r["calibration"], r["bid"]
            lines.append(f"| {r['tables']} | {r['subset']} | {c.n} | {_f(c.mean_predicted)} | "
                         f"{_f(c.observed)} | {_f(c.brier)} | {_f(c.log_loss)} | {_f(c.ece)} | "
                         f"{_f(b.mean_predicted)} | {_f(b.brier)} | {_f(b.ece)} |")
    else:
        lines.append("No attempt of a networks policy records P(H=Yes | C=Yes, evidence).")
    write_atomic(out / "success.png", _success_png(srows))
    if prows:
        write_atomic(out / "paired.png", _paired_png(prows))
    if crows:
        write_atomic(out / "reliability.png", _reliability_png(crows))
    report = out / "report.md"
    write_atomic(report, "\n".join(lines) + "\n")
    return report
