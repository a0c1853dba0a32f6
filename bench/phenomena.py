"""Tables of the phenomena sweeps run by bench/phenomena.sh: each result as the mean over the
seeds +/- their standard deviation, then the seeds' own values. Standard library only."""

import json
import math
import os
import sys


def runs(root, name):
    """{seed: {variant: analysis}} for the seeds run of scenario `name` (a single scenario
    counts as one variant named '-')."""
    out = {}
    base = os.path.join(root, name)
    for seed_dir in sorted(os.listdir(base)):
        path = os.path.join(base, seed_dir)
        seed = seed_dir.split("-")[-1]
        if os.path.exists(os.path.join(path, "analysis.json")):
            out[seed] = {"-": load(path)}
        else:
            out[seed] = {v: load(os.path.join(path, v)) for v in sorted(os.listdir(path))
                         if os.path.exists(os.path.join(path, v, "analysis.json"))}
        sweep = os.path.join(path, "sweep.json")
        if os.path.exists(sweep):
            with open(sweep) as f:
                out[seed]["sweep.json"] = json.load(f)
    return out


def load(path):
    with open(os.path.join(path, "analysis.json")) as f:
        return json.load(f)


def show(fmt, x):
    """`x` in `fmt`, without the sign of a value that rounds to zero."""
    text = fmt.format(x)
    return text.lstrip("-") if text.startswith("-") and float(text) == 0 else text


def stats(values, fmt):
    """'mean ± std (v1, v2, …)' of the values that exist."""
    v = [x for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))]
    if not v:
        return "—"
    m = sum(v) / len(v)
    s = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else float("nan")
    each = ", ".join(show(fmt, x) for x in v)
    return f"{show(fmt, m)} ± {show(fmt, s)} ({each})"


def variants(r):
    """The variants in the scenario's order (as sweep.json lists them), then any others."""
    names = []
    for per_seed in r.values():
        listed = [v["name"] for v in per_seed.get("sweep.json", {}).get("variants", [])]
        names += [v for v in listed if v in per_seed and v not in names]
    for per_seed in r.values():
        names += [v for v in per_seed if v != "sweep.json" and v not in names]
    return names


def table(head, rows):
    print("| " + " | ".join(head) + " |")
    print("|" + " --- |" * len(head))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    print()


def repose(r):
    rows = []
    for v in variants(r):
        a = [s.get(v, {}).get("repose", {}) or {} for s in r.values()]
        rows.append([v, stats([x.get("angle_deg") for x in a], "{:.1f}"),
                     stats([x.get("uncertainty_deg") for x in a], "{:.1f}")])
    table(["variant", "angle of repose (°): mean ± sd over seeds (each seed)", "each seed's wedge uncertainty (°)"], rows)


def forces(r):
    a = [s["-"] for s in r.values()]
    f = [x.get("forces") or {} for x in a]
    b = [x.get("bulk") or {} for x in a]
    rows = [
        ["β of P ∝ exp(−β f/⟨f⟩)", stats([x.get("beta") for x in f], "{:.2f}")],
        ["fit range of f/⟨f⟩", ", ".join(f"{x['fit_range'][0]:.1f}–{x['fit_range'][1]:.1f}" for x in f if "fit_range" in x)],
        ["contacts above the mean (%)", stats([100 * x["fraction_above_mean"] for x in f if "fraction_above_mean" in x], "{:.1f}")],
        ["share of the force they carry (%)", stats([100 * x["strong_force_share"] for x in f if "strong_force_share" in x], "{:.1f}")],
        ["P below the mean / P at the mean", stats([x.get("head_ratio") for x in f], "{:.2f}")],
        ["solid fraction (interior)", stats([x.get("solid_fraction") for x in b], "{:.3f}")],
        ["coordination number", stats([x.get("coordination") for x in b], "{:.2f}")],
        ["contacts counted", stats([x.get("contacts") for x in f], "{:.0f}")],
    ]
    table(["quantity", "mean ± sd over seeds (each seed)"], rows)


def brazil(r):
    rows = []
    for v in variants(r):
        i = [s.get(v, {}).get("intruder") or {} for s in r.values()]
        per = [x["per_period"] * 1e3 if x.get("per_period") is not None else None for x in i]
        d = [x.get("grain_diameter") for x in i if x.get("grain_diameter")]
        per_d = [p / (d[0] * 1e3) if p is not None and d else None for p in per]
        up = [x.get("surfaced_at") for x in i]
        rows.append([v, stats(per, "{:.3f}"), stats(per_d, "{:.3f}"),
                     stats([x.get("gain", 0) * 1e3 for x in i], "{:.1f}"),
                     ", ".join("—" if u is None else f"{u:.2f}" for u in up)])
    table(["variant", "rise per period (mm)", "per period (grain diameters)", "height gained (mm)",
           "reached the surface at t (s), each seed"], rows)


def hopper(r):
    rows = []
    for v in variants(r):
        dd = [s.get(v, {}).get("discharge") or {} for s in r.values()]
        rows.append([v, stats([x["rate"] * 1e3 for x in dd if x.get("rate")], "{:.2f}"),
                     stats([100 * x["max_deviation"] for x in dd if x.get("max_deviation")], "{:.1f}")])
    table(["variant", "W (g/s)", "steady part within (%)"], rows)
    fits = [s["sweep.json"].get("beverloo") for s in r.values() if "sweep.json" in s]
    fits = [f for f in fits if f]
    if fits:
        print("Beverloo fit: C = " + stats([f["c"] for f in fits], "{:.3f}") + ", k = " + stats([f["k"] for f in fits], "{:.2f}"))
        print()


def main():
    root = sys.argv[1]
    for name in sys.argv[2:]:
        r = runs(root, name)
        print(f"### {name} ({len(r)} seeds)\n")
        {"repose": repose, "force-chains": forces, "brazil-nut": brazil, "hopper": hopper}.get(name, lambda _: None)(r)


if __name__ == "__main__":
    main()
