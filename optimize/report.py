"""Results of a study: results.json, report.md and figures (history, final vs baseline,
objective slices, convergence against the gradient-free methods; d_sweep: sweep curves
with the gradient optima; comfort_limit: the speed scan). Files are written atomically
(trackjax.write_json; results.json holds no NaN: non-finite values are null). Figures are
drawn on their own matplotlib Figure (no pyplot): the caller's backend is untouched."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from trackjax import write_json, write_text


def figures(res, outdir: Path) -> list[Path]:
    outdir.mkdir(parents=True, exist_ok=True)
    if res["kind"] == "d_sweep":
        return _fig_d_sweep(res, outdir)
    if res["kind"] == "scaling":
        return [fig_scaling(res, outdir / "scaling.png")]
    paths = []
    g = res["gradient"]
    fig = Figure(figsize=(13, 3.6))
    ax = fig.subplots(1, 3)
    for s in sorted({h["start"] for h in g["history"]}):
        hs = [h for h in g["history"] if h["start"] == s]
        it = [h["it"] for h in hs]
        ax[0].semilogy(it, [h.get("merit", h["J"]) for h in hs], "o-", ms=3,
                       label=f"start {s}")
        ax[2].semilogy(it, [max(h["grad_norm"], 1e-16) for h in hs], "o-", ms=3)
        if res["constraints"]:
            names = res["metric_names"]
            for k in res["constraints"]:
                ax[1].plot(it, [h["constraints"][names.index(k)] for h in hs], "o-", ms=3,
                           label=f"{k} (start {s})")
    ax[1].axhline(1.0, color="k", ls="--", lw=0.8)
    ax[0].set_ylabel("objective J (merit: terms + exterior penalty)")
    ax[1].set_ylabel("constraint / limit (worst condition)")
    ax[2].set_ylabel("|dJ/du|")
    for a in ax:
        a.set_xlabel("iteration")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    if res["constraints"]:
        ax[1].legend(fontsize=6)
    fig.suptitle(f"{res['name']}: {g['method']} history", fontsize=10)
    fig.tight_layout()
    paths.append(_save(fig, outdir / "history.png"))

    fig = Figure(figsize=(6.5, 4))
    ax = fig.subplots()
    for key, label in (("gradient", f"gradient ({g['method']})"), ("nelder_mead", "Nelder-Mead"),
                       ("cma_es", "CMA-ES"), ("random", "random search"), ("grid", "grid sweep")):
        r = res.get(key)
        if not r:
            continue
        sims, best, b = [], [], np.inf
        spent = 0.0
        for e in r["evals"]:
            spent += e["cost"] * res["sims_per_eval"]
            if e["J"] is not None:
                b = min(b, e["J"])
            sims.append(spent)
            best.append(b)
        if key == "grid":
            ax.plot([sims[-1]], [best[-1]], "s", ms=8, label=f"{label} ({len(sims)} points)")
        else:
            ax.semilogx(sims, best, "-", label=label)
    c = res["comparison"]
    ax.axhline(c["target"], color="k", ls=":", lw=0.8, label="best + 1 %")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("simulations (forward equivalents)")
    ax.set_ylabel("best objective so far")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(_save(fig, outdir / "convergence.png"))

    conds = list(res["baseline"]["metrics"])
    keys = list(res["terms"]) + [k for k in res["constraints"] if k not in res["terms"]]
    extra = [k for k in ("dlc", "absorbed_power", "body_acc_wk_rms", "stroke_rms",
                         "driver_wk_rms", "F_ratio", "D_ratio", "S_ratio", "W_ratio")
             if k in res["metric_names"] and k not in keys]
    keys = (keys + extra)[:6]
    fig = Figure(figsize=(3 * len(keys), 3.4))
    ax = fig.subplots(1, len(keys), squeeze=False)
    xs = np.arange(len(conds))
    for a, k in zip(ax[0], keys, strict=True):
        before = [res["baseline"]["metrics"][c][k] for c in conds]
        after = [res["optimum"]["metrics"][c][k] for c in conds]
        a.bar(xs - 0.2, before, 0.4, label="baseline")
        a.bar(xs + 0.2, after, 0.4, label="optimum")
        if k in res["constraints"]:
            a.axhline(res["constraints"][k], color="k", ls="--", lw=0.8)
        a.set_xticks(xs, conds, fontsize=7, rotation=30)
        a.set_title(k, fontsize=9)
    ax[0][0].legend(fontsize=7)
    fig.suptitle(f"{res['name']}: final design vs baseline (seed means; dashed: limit)",
                 fontsize=10)
    fig.tight_layout()
    paths.append(_save(fig, outdir / "final_vs_baseline.png"))

    sl = res["slices"]
    if res.get("pareto"):
        paths.append(fig_pareto(res, outdir / "pareto.png"))
    if not sl:
        return paths
    fig = Figure(figsize=(3.6 * len(sl), 3.3))
    ax = fig.subplots(1, len(sl), squeeze=False)
    for a, (name, s), v in zip(ax[0], sl.items(), res["variables"], strict=True):
        x = np.array(s["x"]) * v["scale"]
        j = np.array([np.nan if q is None else q for q in s["J"]])
        a.semilogx(x, j, "o-", ms=3) if v["transform"] != "logit" else a.plot(x, j, "o-", ms=3)
        i = res["variables"].index(v)
        a.axvline(res["optimum"]["x"][i] * v["scale"], color="C1", label="optimum")
        a.axvline(res["baseline"]["x"][i] * v["scale"], color="C2", ls=":", label="baseline")
        a.set_xlabel(f"{name} [{v['unit']}]")
        a.set_ylabel("J")
        a.set_yscale("log")
        a.grid(alpha=0.3)
    ax[0][0].legend(fontsize=7)
    fig.suptitle(f"{res['name']}: objective slices through the optimum", fontsize=10)
    fig.tight_layout()
    paths.append(_save(fig, outdir / "slices.png"))

    if "comfort_limit" in res:
        cl = res["comfort_limit"]
        fig = Figure(figsize=(6, 3.8))
        ax = fig.subplots()
        for key in ("baseline", "optimum"):
            ax.plot(cl["speeds_kmh"], cl[key]["mean"], "o-", label=key)
        ax.axhline(cl["limit"], color="k", ls="--", lw=0.8, label=f"{cl['limit']:g} W")
        ax.set_xlabel("speed [km/h]")
        ax.set_ylabel(f"{cl['metric']} (class {cl['road_class']})")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        paths.append(_save(fig, outdir / "comfort_limit.png"))
    return paths


def _fig_d_sweep(res, outdir):
    metrics = sorted({r["metric"] for r in res["rows"]})
    fig = Figure(figsize=(5.5 * len(metrics), 3.8))
    ax = fig.subplots(1, len(metrics), squeeze=False)
    scale = {"D_rms": (1e3, "mm"), "F_rms": (1e-3, "kN")}
    for a, m in zip(ax[0], metrics, strict=True):
        sc, unit = scale.get(m, (1.0, ""))
        for i, r in enumerate(r for r in res["rows"] if r["metric"] == m):
            a.plot(r["sweep_d_mm"], np.array(r["sweep_mean"]) * sc, "o-", ms=3, color=f"C{i}",
                   label=f"{r['speed_kmh']:g} km/h sweep")
            a.plot([r["grad_d_mm"]], [r["grad_value"] * sc], "*", ms=12, color=f"C{i}",
                   markeredgecolor="k")
        a.set_xlabel("tube diameter d [mm]")
        a.set_ylabel(f"{m} [{unit}]")
        a.set_yscale("log")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle("seed-001 sweep (lines) and gradient optima (stars), same road seeds",
                 fontsize=10)
    fig.tight_layout()
    return [_save(fig, outdir / "d_sweep.png")]


METHOD_LABELS = {"gradient": "gradient (L-BFGS)", "cma_es": "CMA-ES (cmaes, IPOP)",
                 "nelder_mead": "Nelder-Mead", "random": "random search"}


def fig_pareto(res, path) -> Path:
    """The comfort-safety front of the weight sweep (1 = baseline on both axes)."""
    pa = res["pareto"]
    fig = Figure(figsize=(5.2, 4.2))
    ax = fig.subplots()
    pts = pa["points"]
    ax.plot([p["comfort"] for p in pts], [p["safety"] for p in pts], "o-", label="optima")
    for p in pts:
        ax.annotate(f"w={p['weight']:g}", (p["comfort"], p["safety"]), fontsize=7)
    ax.plot([1.0], [1.0], "ks", label="baseline")
    ax.set_xlabel("comfort part (1 = baseline): " + ", ".join(pa["comfort"]))
    ax.set_ylabel("safety part (1 = baseline): " + ", ".join(pa["safety"]))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def fig_scaling(res, path) -> Path:
    """Simulations to within 1 % of the best J vs d, one line per method; a method that
    never came within 1 % is drawn at its budget with an upward triangle (a lower bound)."""
    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.subplots()
    dims = [r["d"] for r in res["rows"]]
    for i, m in enumerate(METHOD_LABELS):
        if m not in res["rows"][0]["methods"]:
            continue
        col = f"C{i}"
        vals = [r["methods"][m]["sims_to_1pct"] for r in res["rows"]]
        bud = [r["methods"][m]["budget_sims"] for r in res["rows"]]
        ok = [(d, v) for d, v in zip(dims, vals, strict=True) if v is not None]
        if ok:
            ax.loglog(*zip(*ok, strict=True), "o-", color=col, label=METHOD_LABELS[m])
        # lower bounds, nudged sideways per method so that equal budgets stay visible
        lb = [(d * (1 + 0.04 * (i - 1.5)), b) for d, v, b in zip(dims, vals, bud, strict=True)
              if v is None]
        if lb:
            ax.loglog(*zip(*lb, strict=True), "^", color=col, ms=8, mfc="none",
                      label=f"{METHOD_LABELS[m]}: > budget")
    ax.set_xlabel("number of design variables d")
    ax.set_ylabel("forward-simulation equivalents to within 1 % of the best J")
    ax.set_xticks(dims)
    ax.set_xticklabels([str(d) for d in dims])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.suptitle("dimension scaling (open triangles: never within 1 %, drawn at the budget)",
                 fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def scaling_markdown(res) -> list[str]:
    """The table of a ``scaling`` study: per d and method, simulations to within 1 %, final
    and out-of-sample J, and the ratio to the gradient method."""
    ms = [m for m in METHOD_LABELS if m in res["rows"][0]["methods"]]
    lines = ["| d | J_best | grad cost | " + " | ".join(
        f"{METHOD_LABELS[m]}: sims to 1 % / final J / out-of-sample J" for m in ms)
        + " | " + " | ".join(f"ratio {METHOD_LABELS[m]}" for m in ms[1:]) + " |",
        "|---" * (3 + 2 * len(ms) - 1) + "|"]
    for r in res["rows"]:
        cells = []
        for m in ms:
            x = r["methods"][m]
            reach = (f"> {x['budget_sims']:.0f}" if x["sims_to_1pct"] is None
                     else f"{x['sims_to_1pct']:.0f}")
            oos = "invalid" if x["oos_J"] is None else f"{x['oos_J']:.4g}"
            cells.append(f"{reach} / {x['best_J']:.4g} / {oos}")
        rat = []
        for m in ms[1:]:
            q = r["ratio_vs_gradient"].get(m)
            rat.append("n/a (gradient not within 1 %)" if q is None else
                       (f">= {q['value']:.1f}" if q["lower_bound"] else f"{q['value']:.1f}"))
        lines.append(f"| {r['d']} | {r['J_best']:.5g} | {r['grad_cost']['grad_cost']:.2f} | "
                     + " | ".join(cells) + " | " + " | ".join(rat) + " |")
    return lines


def _save(fig, path):
    fig.savefig(path, dpi=100)
    return path


def _fmt_x(res, x):
    return ", ".join(f"{v['name']} = {xi * v['scale']:.4g} {v['unit']}"
                     for v, xi in zip(res["variables"], x, strict=True))


def _s(v, fmt="{:.0f}"):
    return "not reached" if v is None else fmt.format(v)


def markdown(res, figs) -> str:
    lines = [f"# {res['name']}: {res['title']}", "",
             f"Generated by `python -m optimize {res['study'].get('_file', res['name'])}` "
             f"({res['machine']}; wall time {res['wall_s']:.0f} s).", ""]
    if res["kind"] == "scaling":
        lines += scaling_markdown(res) + ["", "Simulations are forward-simulation equivalents "
                                          "(a gradient evaluation counts its measured cost); "
                                          "ratios are the baseline's simulations to within 1 % "
                                          "over the gradient method's (>= : the baseline never "
                                          "came within 1 %, its budget over the gradient's)."]
    elif res["kind"] == "d_sweep":
        lines += ["| metric | speed [km/h] | sweep grid min [mm] | sweep vertex [mm] (95 % CI) | "
                  "gradient optimum [mm] | grid step [mm] | within one step | iterations | "
                  "sims gradient | sims grid | check vs sweep at 6 mm |", "|---" * 11 + "|"]
        for r in res["rows"]:
            ci = r["vertex_ci95_mm"]
            lines.append(f"| {r['metric']} | {r['speed_kmh']:g} | {r['grid_min_d_mm']:g} | "
                         f"{r['vertex_d_mm']:.2f} ({ci[0]:.2f}-{ci[1]:.2f}) | "
                         f"{r['grad_d_mm']:.3f} | {r['grid_step_mm']:g} | "
                         f"{'yes' if r['within_one_step'] else 'NO'} | {r['iterations']} | "
                         f"{r['sims_gradient']:.0f} | {r['sims_grid']} | "
                         f"{_s(r['consistency_vs_sweep_at_6mm'], '{:.1e}')} |")
        lines += ["", f"Gradient evaluation cost: {res['grad_cost']['grad_cost']:.2f} forward "
                  "evaluations (measured).", ""]
    else:
        c = res["comparison"]
        lines += ["## Optimum vs baseline", "",
                  f"* baseline: {_fmt_x(res, res['baseline']['x'])}: J = "
                  f"{res['baseline']['J']:.5g} (terms {res['baseline']['terms']:.5g}, penalty "
                  f"{res['baseline']['penalty']:.3g})",
                  f"* optimum ({res['gradient']['method']}): {_fmt_x(res, res['optimum']['x'])}:"
                  f" J = {res['optimum']['J']:.5g} (terms {res['optimum']['terms']:.5g}, "
                  f"penalty {res['optimum']['penalty']:.3g})", ""]
        names = list(res["terms"]) + [k for k in res["constraints"] if k not in res["terms"]]
        lines += ["| condition | " + " | ".join(f"{k} base -> opt" for k in names) + " |",
                  "|---" * (len(names) + 1) + "|"]
        for cond in res["baseline"]["metrics"]:
            cells = []
            for k in names:
                b, o = res["baseline"]["metrics"][cond][k], res["optimum"]["metrics"][cond][k]
                lim = res["constraints"].get(k)
                mark = "" if lim is None else (" ok" if o <= lim * 1.0 else " **>limit**")
                cells.append(f"{b:.4g} -> {o:.4g}{mark}")
            lines.append(f"| {cond} | " + " | ".join(cells) + " |")
        lines += ["", "## Simulations to come within 1 % of the best objective", "",
                  f"Best objective found (any method): {c['J_best']:.5g}; target "
                  f"{c['target']:.5g}. A gradient evaluation counts as "
                  f"{res['grad_cost']['grad_cost']:.2f} forward simulations (measured wall-time "
                  f"ratio); {res['sims_per_eval']} simulations per evaluation.", "",
                  "| method | best J | simulations to 1 % | ratio to gradient |",
                  "|---|---|---|---|",
                  f"| gradient ({res['gradient']['method']}, all starts) | "
                  f"{res['gradient']['best']['J']:.5g} | {_s(c['gradient_all_starts'])} | 1 |",
                  f"| gradient, first start only | - | {_s(c['gradient_first_start'])} | - |"]
        if res["grid"]:
            lines.append(f"| grid {res['grid']['n']}^{len(res['variables'])} | "
                         f"{res['grid']['best']['J']:.5g} | {_s(c['grid'])} | "
                         f"{_s(c['ratio_grid'], '{:.2f}')} |")
        if res["nelder_mead"]:
            lines.append(f"| Nelder-Mead ({res['nelder_mead']['n_evals']} evals) | "
                         f"{res['nelder_mead']['best']['J']:.5g} | {_s(c['nelder_mead'])} | "
                         f"{_s(c['ratio_nelder_mead'], '{:.2f}')} |")
        for key, label in (("cma_es", "CMA-ES"), ("random", "random search")):
            r = res.get(key)
            if r:
                lo = c.get(f"ratio_{key}_lower")
                ratio = (f">= {lo:.2f} (never within 1 %)" if lo is not None
                         else _s(c.get(f"ratio_{key}"), "{:.2f}"))
                lines.append(f"| {label} ({r['n_evals']} evals) | {_s(r['best']['J'], '{:.5g}')}"
                             f" | {_s(c.get(key))} | {ratio} |")
        oos = res.get("out_of_sample")
        if oos:
            lines += ["", "## Out of sample: the designs on fresh road seeds", "",
                      f"Each design re-evaluated on road seeds drawn from seed {oos['seed']} "
                      "(never optimised on), same normalisation; J = terms + exterior penalty.",
                      "", "| design | J (optimisation seeds) | J (fresh seeds) | constraint / "
                      "limit (fresh) |", "|---|---|---|---|"]
            for k, v in oos["designs"].items():
                if not v["valid"]:
                    lines.append(f"| {k} | invalid | invalid | - |")
                    continue
                cr = ", ".join(f"{a} {b:.3f}" for a, b in v["constraint_ratio_out"].items())
                lines.append(f"| {k} | {v['J_in']:.5g} | {v['J_out']:.5g} | {cr or '-'} |")
        pa = res.get("pareto")
        if pa:
            lines += ["", "## Comfort-safety Pareto front (weight sweep)", "",
                      f"comfort = {pa['comfort']}, safety = {pa['safety']}; each part "
                      "normalised to 1 at the baseline design; J_w = w comfort + (1 - w) "
                      "safety, constraints as in the study.", "",
                      "| w | comfort | safety | constraint / limit | iterations | sims |",
                      "|---|---|---|---|---|---|"]
            for q in pa["points"]:
                cr = ", ".join(f"{a} {b:.3f}" for a, b in q["constraint_ratio"].items())
                lines.append(f"| {q['weight']:g} | {q['comfort']:.4f} | {q['safety']:.4f} | "
                             f"{cr or '-'} | {q['iterations']} | {q['sims']:.0f} |")
        fd = res["fd_check"]
        lines += ["", "## Gradient vs central finite differences", "",
                  "| point | autodiff dJ/du (forward or reverse mode) | central differences "
                  "| rel. error |",
                  "|---|---|---|---|"]
        for k, r in fd.items():
            lines.append(f"| {k} | {', '.join(f'{v:.6g}' for v in r['grad'])} | "
                         f"{', '.join(f'{v:.6g}' for v in r['fd'])} | "
                         f"{', '.join(f'{v:.1e}' for v in r['rel_err'])} |")
        gq = res.get("gradient_quality")
        if gq:
            lines += ["", "## Gradient variance vs number of road seeds", "",
                      "std over disjoint seed sets of the S-seed gradient, relative to the "
                      f"gradient over all {max(gq['seeds']) * gq['n_sets']} seeds:", "",
                      "| S | sets | " + " | ".join(f"d/du {v['name']}"
                                                   for v in res["variables"]) + " |",
                      "|---" * (2 + len(res["variables"])) + "|"]
            for r in gq["rows"]:
                lines.append(f"| {r['S']} | {r['n_sets']} | "
                             + " | ".join(f"{v:.3f}" for v in r["rel_std"]) + " |")
        if "comfort_limit" in res:
            cl = res["comfort_limit"]
            lines += ["", f"## Comfort limit: {cl['metric']} <= {cl['limit']:g} on class "
                      f"{cl['road_class']}", "",
                      "| design | highest speed [km/h] | same, constraints also met [km/h] |",
                      "|---|---|---|"]
            for k in ("baseline", "optimum"):
                v, w = cl[k]["limit_speed_kmh"], cl[k].get("limit_speed_feasible_kmh")
                lines.append(f"| {k} | {_s(v, '{:.1f}')} | {_s(w, '{:.1f}')} |")
            lines += ["", "| speed [km/h] | " + " | ".join(f"{v:g}" for v in cl["speeds_kmh"])
                      + " |", "|---" * (1 + len(cl["speeds_kmh"])) + "|"]
            for k in ("baseline", "optimum"):
                lines.append(f"| {k}: {cl['metric']} | "
                             + " | ".join(f"{v:.3g}" for v in cl[k]["mean"]) + " |")
                for c, vals in cl[k].get("constraint_ratio", {}).items():
                    lines.append(f"| {k}: {c} | " + " | ".join(f"{v:.3g}" for v in vals) + " |")
        lines += ["", "## Messages", ""] + [f"* {m}" for m in res["gradient"]["messages"]]
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figs] + [""]
    return "\n".join(lines)


def write(res, outdir) -> Path:
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    figs = figures(res, outdir)
    write_json(outdir / "results.json", res, indent=1)
    md = outdir / "report.md"
    write_text(md, markdown(res, figs))
    return md
