"""The evaluation summary as Markdown tables in the paper's layout."""

from __future__ import annotations


def _cell(values: dict[str, float]) -> str:
    return "/".join(f"{v:.2f}" for v in values.values())


def recall_table(recall: dict[str, dict[str, dict[str, float]]]) -> str:
    """Rows: variants; columns: top-k; each cell the recall within each threshold."""
    first = next(iter(recall.values()))
    ks = list(first)
    eps = "/".join(f"{e} m" for e in first[ks[0]])
    lines = [
        f"| variant (recall within {eps}) | " + " | ".join(f"k={k}" for k in ks) + " |",
        "|---|" + "---|" * len(ks),
    ]
    for name, by_k in recall.items():
        lines.append(f"| {name} | " + " | ".join(_cell(by_k[k]) for k in ks) + " |")
    return "\n".join(lines)


def markdown_report(summaries: dict) -> str:
    parts = [
        f"# Localization recall: {summaries['split']} split, {summaries['num_queries']} "
        f"queries, {summaries['num_cells']} cells\n",
        recall_table(summaries["recall"]),
    ]
    reader = summaries.get("reader")
    if reader:
        a = reader["hint_accuracy"]
        parts.append(
            f"\nHeld-out phrasing (`*_free` rows, with {reader['colours_left_out']:.0%} of the "
            f"colours left out): the reader got {a['all']:.2f} of "
            f"{reader['hints']} hints fully right (class {a['class']:.2f}, colour "
            f"{a['color']:.2f}, relation {a['relation']:.2f}); "
            f"{reader['refused_descriptions']} descriptions refused. `fine_free_as_written`: "
            "the hints as the generator wrote them (a perfect reader)."
        )
    calibration = summaries.get("calibration")
    if calibration:
        parts += [
            "\n## How sure the answers are (expected calibration error, ECE)\n",
            "| variant | within | ECE of the best answers | ECE of all top-k answers |",
            "|---|---|---|---|",
        ]
        for name, by_distance in calibration.items():
            for distance, r in by_distance.items():
                parts.append(
                    f"| {name} | {distance} m | {r['best_answer']['ece']:.3f} | "
                    f"{r['all_answers']['ece']:.3f} |"
                )
    fine_stage = summaries.get("fine_stage")
    if fine_stage:
        names = [n for n in ("cell_centre", "matched_mean", "fine") if n in fine_stage]
        eps = list(fine_stage[names[0]])
        parts += [
            "\n## Fine stage in the ground-truth cell (share within "
            + "/".join(f"{e} m" for e in eps)
            + ")\n",
            "| estimate | " + " | ".join(f"{e} m" for e in eps) + " |",
            "|---|" + "---|" * len(eps),
        ]
        labels = {
            "cell_centre": "cell centre",
            "matched_mean": "mean of matched instances",
            "fine": "fine model",
        }
        for n in names:
            parts.append(
                f"| {labels[n]} | " + " | ".join(f"{fine_stage[n][e]:.2f}" for e in eps) + " |"
            )
        if "matching" in fine_stage:
            m = fine_stage["matching"]
            parts.append(
                f"\nHint-to-instance matching: precision {m['precision']:.2f}, "
                f"recall {m['recall']:.2f}"
            )
    return "\n".join(parts) + "\n"
