"""The study's report.md, rendered from results.json's content (numbers are never typed in)."""

from __future__ import annotations

from pathlib import Path

from apps._study_report import fmt, md_table

from ama_pin.core.io import write_text_atomic


def write_report(results: dict, path: Path) -> None:
    """Write report.md from the results of the parts that ran."""
    meta = results["meta"]
    lines = ["# Model-accuracy study: nominal (paper Eq. 8) vs full Pinocchio dynamics", "",
             f"Last updated by `{meta['command']}` on {meta['date']} (Python {meta['python']}, "
             f"{meta['machine']}; {meta['wall_s']:.0f} s); each section names the command that "
             "made it. Every number below is in "
             "`results.json` and the CSV files beside this report; method and assumptions: "
             "[docs/studies.md](../../studies.md)."]
    if meta.get("quick"):
        lines += ["", "> **--quick run**: small grids and sweeps, a smoke test — not the "
                  "report's numbers."]
    for key, section in (("identify", _table_section), ("q1", _q1), ("q2", _q2), ("q3", _q3),
                         ("q4", _q4), ("q5", _table_section), ("timing", _timing),
                         ("scale", _scale)):
        if key in results:
            gen = results[key].get("generated")
            lines += ["", *section(results[key])]
            if gen:
                lines += ["", f"<sub>This section: `{gen['command']}`, {gen['date']}, "
                          f"{gen['wall_s']:.0f} s.</sub>"]
    write_text_atomic(path, "\n".join(lines) + "\n")


def _figure(name: str, caption: str) -> list[str]:
    return [f"![{caption}]({name})", f"*{caption}*", ""]


def _q1(q1: dict) -> list[str]:
    lines = ["## Q1 — How wrong is the nominal model?", "",
             "Torque error τ_nominal − τ_full of the nominal inverse dynamics (Eq. 8: constant "
             "diagonal M0, no Coriolis, G0_i = −m_i g a_i sin q_i) against Pinocchio's RNEA, over a "
             f"{q1['n_grid']} × {q1['n_grid']} grid of (θ2, θ3) ∈ [−π, π]² (θ1 does not enter M, "
             "C, G), for the nominal arm (\"unloaded\") and for the standard scenario's plant "
             f"(payload {q1['payload_kg']} kg at the wrist, link masses × {q1['mass_scale']}). "
             "The error is split with Pinocchio into inertia (diagonal of the CRBA M minus M0), "
             "inertia coupling (off-diagonal M), Coriolis/centrifugal (nonLinearEffects − "
             "gravity) and gravity (computeGeneralizedGravity − G0); the terms sum to the total.",
             "", "Motion conditions (q̇, q̈ the same in every cell):", ""]
    for c in q1["conditions"]:
        lines.append(f"- **{c['name']}**: q̇ = {list(c['dq_rad_s'])} rad/s, "
                     f"q̈ = {list(c['ddq_rad_s2'])} rad/s²")
    lines += ["", md_table(q1["rows"], [
        ("model", "full model"), ("condition", "condition"), ("joint", "joint"),
        ("rms_error_nm", "RMS error [N·m]"), ("max_abs_error_nm", "max |error| [N·m]"),
        ("rms_tau_full_nm", "RMS τ_full [N·m]"), ("rms_inertia_diagonal_nm", "inertia diag."),
        ("rms_inertia_coupling_nm", "coupling"), ("rms_coriolis_centrifugal_nm", "Coriolis"),
        ("rms_gravity_nm", "gravity"), ("dominant_term", "dominant")]), ""]
    if q1.get("model_comparison"):
        lines += ["Along the standard trajectory, the RMS torque error against the plant of "
                  "each model the controllers can use (the identified one from the study's "
                  "excitation, section *Identification*):", "",
                  md_table(q1["model_comparison"], [("model", "controller model"),
                                                    ("joint", "joint"),
                                                    ("rms_error_nm", "RMS error [N·m]")]), ""]
    lines += _q1_findings(q1)
    for name in q1["figures"]:
        kind = name.split("_")[1]
        caption = {"heatmap": "|τ_nominal − τ_full| over (θ2, θ3), per joint and condition",
                   "terms": "RMS of each error term per joint",
                   "trajectory": "error along the standard trajectory and its terms"}[kind]
        model = "plant" if "plant" in name else "unloaded arm"
        lines += _figure(name, f"{caption} — {model}")
    return lines


def _q1_findings(q1: dict) -> list[str]:
    lines = ["**Findings (computed):**", ""]
    for model, joints in q1.get("gravity_shape", {}).items():
        for j in joints:
            if j["correlation"] is not None:
                lines.append(f"- gravity shape, {model}, joint {j['joint']}: correlation of Eq. 8's "
                             f"G0 with Pinocchio's G over the grid = {fmt(j['correlation'])}; even "
                             f"the best rescaling k·G0 (k = {fmt(j['best_scale'])}) leaves "
                             f"{fmt(j['rms_unexplained_nm'])} N·m RMS of "
                             f"{fmt(j['rms_gravity_full_nm'])} N·m unexplained")
    for model, summary in q1["trajectory"].items():
        for j in summary["joints"]:
            ratio = (j["rms_error_nm"] / j["rms_tau_full_nm"]) if j["rms_tau_full_nm"] else None
            lines.append(f"- along the standard trajectory, {model}, joint {j['joint']}: RMS error "
                         f"{fmt(j['rms_error_nm'])} N·m = {fmt(ratio)} × the RMS torque; "
                         f"dominant term: {j['dominant_term']}")
    return lines + [""]


def _q2(q2: dict) -> list[str]:
    return ["## Q2 — What does it cost in closed loop?", "", *q2.get("intro", []), "",
            md_table(q2["rows"], q2["columns"]), "", *q2.get("notes", []), "",
            *[line for name, cap in q2.get("figures", []) for line in _figure(name, cap)]]


def _q3(q3: dict) -> list[str]:
    lines = ["## Q3 — How robust?", "", *q3.get("intro", []), ""]
    for axis in q3["axes"]:
        lines += [f"### {axis['title']}", "", md_table(axis["rows"], q3["columns"]), ""]
        lines += [line for name, cap in axis.get("figures", []) for line in _figure(name, cap)]
    return lines + q3.get("notes", [])


def _q4(q4: dict) -> list[str]:
    return ["## Q4 — IK under geometric error", "", *q4.get("intro", []), "",
            md_table(q4["rows"], q4["columns"]), "", *q4.get("notes", []), "",
            *[line for name, cap in q4.get("figures", []) for line in _figure(name, cap)]]


def _timing(t: dict) -> list[str]:
    return ["## Running at scale: timings", "", *t.get("intro", []), "",
            md_table(t["rows"], t["columns"]), "", *t.get("notes", [])]


def _scale(s: dict) -> list[str]:
    return [f"## Running at scale: {s['title']}", "", *s.get("intro", []), "",
            md_table(s["rows"], s["columns"]), ""]


def _table_section(part: dict) -> list[str]:
    """A section of title, intro, one table, notes and figures."""
    return [f"## {part['title']}", "", *part.get("intro", []), "",
            md_table(part["rows"], part["columns"]), "", *part.get("notes", []), "",
            *[line for name, cap in part.get("figures", []) for line in _figure(name, cap)]]
