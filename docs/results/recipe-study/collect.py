"""Gather the recipe study's runs (issue 35) into study.csv, study.json, study.md and study.png,
with the paired verdicts of docs/reproducing.md's rule (msdpn_bench.report.claims).

usage: .venv/bin/python docs/results/recipe-study/collect.py OUT_ROOT RESULTS_FOLDER

OUT_ROOT holds one folder per run, ``<sitting>-<row>-s<seed>`` (``units.sh``: ``ablation --table
csfa --rows ROW --set seed=SEED --budgets 4 --out ...``, its stderr in ``OUT_ROOT/../logs``);
each sitting is one recipe, one factor changed from the quick preset's (``SITTINGS``). A row a
sitting did not train (1 stage, for a factor that changes only the later stages) is paired with
the base recipe's, seed by seed; only the seeds both rows have are paired.
"""

from __future__ import annotations

import csv
import io
import json
import re
import sys
from pathlib import Path
from typing import Any

from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report.claims import beats
from msdpn_bench.report.plots import pyplot

#: sitting -> what it changes from the quick preset (the ``--set`` of units.sh)
SITTINGS = {
    "base": "today's recipe (quick preset: lr 1e-3 x0.9 per epoch, loss.stages=last, stage_input=map, 72x96)",
    "all": "loss.stages=all",
    "wsd": "optim.schedule=wsd (warmup 50, cooldown 0.2)",
    "features": "model_args.msdpn.stage_input=features",
    "lr1e-4": "optim.lr=1e-4",
    "rgbdmap": "model_args.msdpn.stage_input=rgbd+map",
    "size114": "data.size=[114,152]",
}
METRICS = ("rmse", "rel", "delta1")
#: The base recipe's seeds 0 and 1 at budget 4, measured before: step 384 of the 960-step runs of
#: ``ablation --table csfa --rows 1,2-conv --seeds 2 --budgets 1,4,10`` (2026-12-24), which are,
#: bit for bit, the runs of ``--budgets 4`` (their key leaves out their length; base-1-s0 checks it)
EARLIER = Path(__file__).resolve().parent.parent / "learning-curves" / "ablation-csfa-seeds-curves.json"
UNIT = re.compile(r"^(?P<sitting>.+)-(?P<row>1|2-conv)-s(?P<seed>\d+)$")
TRAINED = re.compile(r": (?:training into|reusing) (?P<folder>\S+)")


def seeds_of(root: Path) -> dict[str, dict[str, dict[int, tuple[DepthMetrics, dict[str, Any]]]]]:
    """sitting -> row -> seed -> (its metrics at budget 4, what else the run says: steps, training
    seconds, where it came from (its run folder), its configuration)."""
    found: dict[str, dict[str, dict[int, tuple[DepthMetrics, dict[str, Any]]]]] = {}
    for folder in sorted(root.iterdir()):
        unit = UNIT.match(folder.name)
        if not unit or not (folder / "done").is_file():
            continue
        [point] = json.loads((folder / "curves.json").read_text())["points"]
        err = (root.parent / "logs" / f"{folder.name}.err").read_text()
        run = Path(TRAINED.search(err)["folder"])  # type: ignore[index]
        about = {"budget": point["budget"], "steps": point["steps"], "train_s": point["train_s"],
                 "source": str(run), "config": json.loads((run / "config.json").read_text())["config"]}
        found.setdefault(unit["sitting"], {}).setdefault(unit["row"], {})[int(unit["seed"])] = (
            DepthMetrics.from_dict(point["metrics"]), about)
    for point in json.loads(EARLIER.read_text())["points"]:
        if point["budget"] != 4.0:
            continue
        for seed, m in enumerate(point["metrics"]["seeds"]):
            about = {"budget": 4.0, "steps": point["steps"], "train_s": None, "source": f"docs/results/learning-curves/{EARLIER.name}",
                     "config": f"the base recipe's, seed {seed}, trained to 960 steps and kept at 384"}
            base = found.setdefault("base", {}).setdefault(point["row"], {})
            base.setdefault(seed, (DepthMetrics.from_dict(m), about))
    return found


def paired(a: dict[int, Any], b: dict[int, Any]) -> tuple[DepthMetrics, DepthMetrics] | None:
    """The two rows' metrics over the seeds both have (their mean, each seed kept)."""
    seeds = sorted(set(a) & set(b))
    if not seeds:
        return None
    return (DepthMetrics.mean_of([a[s][0] for s in seeds]), DepthMetrics.mean_of([b[s][0] for s in seeds]))


def main(root: Path, results: Path) -> None:
    found = seeds_of(root)
    base = found.get("base", {})
    records, verdicts = [], []
    for sitting, rows in found.items():
        for row, seeds in rows.items():
            for seed, (m, about) in sorted(seeds.items()):
                records.append({"sitting": sitting, "recipe": SITTINGS[sitting], "row": row, "seed": seed,
                                **{k: getattr(m, k) for k in METRICS}, **about})
        one = rows.get("1", base.get("1", {}))
        pairs = [("2 stages (2-conv) beat 1", "2-conv", rows.get("2-conv", {}), "1", one)]
        if sitting != "base":
            pairs += [(f"{sitting} beats the base recipe, {r}", sitting, rows[r], "base", base.get(r, {}))
                      for r in ("1", "2-conv") if r in rows]
        for text, w_name, w, l_name, lo in pairs:
            both = paired(w, lo)
            if both is None:
                continue
            for metric in METRICS:
                c = beats("recipe study", text, (w_name, both[0]), (l_name, both[1]), metric=metric)
                verdicts.append({"sitting": sitting, "claim": text, "metric": metric, "verdict": c.verdict,
                                 "difference": c.difference, "seeds": c.seeds, "evidence": c.evidence})
    results.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, ["sitting", "recipe", "row", "seed", *METRICS, "steps", "train_s", "source"], extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(records)
    (results / "study.csv").write_text(buf.getvalue())
    (results / "study.json").write_text(json.dumps({"recipes": SITTINGS, "runs": records, "verdicts": verdicts},
                                                   indent=2) + "\n")
    (results / "study.md").write_text(_markdown(records, verdicts))
    _plot(found, results / "study.png")


def _markdown(records: list[dict[str, Any]], verdicts: list[dict[str, Any]]) -> str:
    """Each recipe's runs (RMSE [mm] per seed, and the mean) and the paired verdicts, as Markdown."""
    seeds = sorted({r["seed"] for r in records})
    lines = ["# The recipe study: runs and verdicts", "",
             "Written by `collect.py` from the runs ([how they ran](README.md)); RMSE in mm at budget 4.", "",
             "| recipe | row | " + " | ".join(f"seed {s}" for s in seeds) + " | mean |",
             "|---|---|" + "---:|" * (len(seeds) + 1)]
    for (sitting, row) in dict.fromkeys((r["sitting"], r["row"]) for r in records):
        got = {r["seed"]: r["rmse"] for r in records if (r["sitting"], r["row"]) == (sitting, row)}
        cells = [f"{got[s]:.0f}" if s in got else "-" for s in seeds]
        lines.append(f"| {sitting} | {row} | " + " | ".join(cells) + f" | {sum(got.values()) / len(got):.0f} |")
    lines += ["", "| recipe | claim | metric | seeds | paired difference | verdict | evidence |",
              "|---|---|---|---:|---:|---|---|"]
    for v in verdicts:  # the difference in the claim's favour, to 3 significant digits (REL's too)
        diff = "-" if v["difference"] is None else f"{v['difference']:.3g}"
        lines.append(f"| {v['sitting']} | {v['claim']} | {v['metric']} | {v['seeds']} | {diff} | {v['verdict']} | "
                     f"{v['evidence']} |")
    return "\n".join(lines) + "\n"


def _plot(found: dict[str, dict[str, dict[int, tuple[DepthMetrics, dict[str, Any]]]]], path: Path) -> None:
    """RMSE of each seed, per recipe: 1 stage and 2-conv side by side, each seed a marker, the
    seeds' mean a bar (a recipe that leaves 1 stage as it is shows the base recipe's, hollow)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 3.8), dpi=120)
    base_one = found.get("base", {}).get("1", {})
    for i, rows in enumerate(found.values()):
        for j, row in enumerate(("1", "2-conv")):
            seeds = rows.get(row) or (base_one if row == "1" else {})
            if not seeds:
                continue
            x, ys = i + (j - 0.5) * 0.35, [m.rmse for m, _ in seeds.values()]
            own = row in rows
            ax.scatter([x] * len(ys), ys, marker="s" if row == "1" else "o", color=f"C{j}",
                       facecolors=None if own else "none", label=row if i == 0 else None)
            ax.hlines(sum(ys) / len(ys), x - 0.12, x + 0.12, color=f"C{j}")
    ax.set_xticks(range(len(found)), list(found), fontsize=8)
    ax.set_ylabel("RMSE [mm], each seed (lower is better)")
    ax.set_title("Recipe study: 1 stage and 2-conv, ref-d, L_r, budget 4 (384 steps of 8)", fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
