"""The text the ``biped`` command prints: one formatter per kind of result, written once.

Each ends with one verdict line (converged in N steps / fell at step N: reason / broke a
constraint at step N: which, or what a design achieved); lists are tables or summaries, the
whole data is in ``--json``.
"""
from __future__ import annotations

import numpy as np

from .serialize import plain


def table(header: list[str], rows: list[list], widths: list[int] | None = None) -> str:
    """A plain-text table: every cell right-aligned under its header."""
    cells = [[str(c) for c in r] for r in rows]
    widths = widths or [max([len(h)] + [len(r[i]) for r in cells]) for i, h in
                        enumerate(header)]
    line = lambda r: "  ".join(c.rjust(w) for c, w in zip(r, widths))   # noqa: E731
    return "\n".join([line(header)] + [line(r) for r in cells])


def number(v, fmt: str = ".3g") -> str:
    return "-" if v is None or v != v else format(v, fmt)


def walk_verdict(d: dict) -> str:
    """The verdict of a walk summary, in one line."""
    if d.get("fell"):
        return f"fell at {d['fell']}"
    first = d.get("first_violation")
    if first:
        n = sum(1 for v in d["violations_per_step"] if v)
        return (f"broke a physical constraint at step {first['step']}: "
                f"{d['violations_per_step'][first['step'] - 1][0].split(': ', 1)[1]} "
                f"({n} step(s) in all): NOT physically valid")
    conv = d.get("steps_to_converge")
    reference = d.get("convergence", "reference") == "reference"
    how = "distance to the reference" if reference else "step-to-step change"
    tol = d.get("convergence_tol")
    if conv is None:
        errs = d["error_per_step"]
        final = (errs[-1] if errs else None) if reference else d.get("final_step_change")
        return (f"did not converge in {d['steps_walked']} steps ({how} {number(final)} at "
                f"the end, tolerance {number(tol)}); every step physically valid")
    return f"converged in {conv} steps ({how} below {number(tol)}), every step physically valid"


def orbit_line(d: dict) -> str | None:
    """Where a walk on a plant with an orbit of its own settled."""
    if d.get("convergence") != "step-to-step":
        return None
    return (f"orbit: step-to-step change {number(d['final_step_change'], '.2e')} at the end, "
            f"{number(d['orbit_distance'], '.4g')} from the gait's reference")


def simulate(d: dict) -> str:
    rows = [[k, n, number(b, ".2e"), number(e, ".3e"), number(u, ".3f")]
            for k, (n, b, e, u) in enumerate(zip(d["gain_index_per_step"],
                                                 d["beta_norm_per_step"], d["error_per_step"],
                                                 d["peak_torque_per_step"]), 1)]
    out = [table(["step", "n_k", "|beta|", "|dx|", "peak u"], rows)]
    if d.get("plant"):
        out.append(plant_line(d["plant"], d.get("gains_of")))
    line = orbit_line(d)
    if line:
        out.append(line)
    out.append(walk_verdict(d))
    return "\n".join(out)


def plant_line(plant: dict, gains_of: str | None = None) -> str:
    """The plant of a walk, where it is not the design model."""
    own = [f"{k} {v['plant']:.4g} (design {v['design']:.4g})"
           for k, v in plant["parameters"].items() if k in plant["differs"]]
    parts = [f"engine {plant['engine']}"] + own
    if plant["torque_delay_ticks"]:
        parts.append(f"torque delay {plant['torque_delay_ticks']} ticks")
    if plant["saturate"]:
        parts.append("saturation")
    if plant.get("free_running_miss_rate") is not None:
        parts.append(f"free-running drives, deadline misses p = "
                     f"{plant['free_running_miss_rate']:g} (seed {plant['miss_seed']})")
    noise = plant.get("noise") or {}
    if noise.get("angle") or noise.get("rate"):
        parts.append(f"noise sigma {noise['angle']:g} rad, {noise['rate']:g} rad/s "
                     f"(seed {noise['seed']})")
    if gains_of:
        parts.append(f"gains of {gains_of}")
    if plant.get("compensate_delay"):
        parts.append(f"the controller compensates {plant['compensate_delay']} ticks of delay")
    if plant.get("observer"):
        parts.append("a state observer of gains {:g} (angles), {:g} (rates)"
                     .format(*plant["observer"]))
    if plant.get("kalman") is not None:
        parts.append("a Kalman filter of process noise {:g} rad, {:g} rad/s per tick"
                     .format(*plant["kalman"]))
    return "plant: " + ", ".join(parts)


def transition(d: dict) -> str:
    rows = [[k, g, m, n, number(e, ".3e"), number(u, ".2f")]
            for k, (g, m, n, e, u) in enumerate(zip(
                d["gait_per_step"], d["mode_per_step"], d["gain_index_per_step"],
                d["error_per_step"], d["peak_torque_per_step"]), 1)]
    out = [table(["step", "gait", "mode", "n_k", "|dx|", "peak u"], rows),
           f"{d['source']} -> {d['target']} ({d['baseline']}), path {' -> '.join(d['path'])}, "
           f"requested after step {d['request_after_step']}; peak torque {d['peak_torque']:.2f} "
           f"N m over the transition window ({d['window_steps']} steps)"]
    if d.get("plant"):
        out.append(plant_line(d["plant"], d.get("gains_of")))
    if d.get("fell") or d.get("first_violation"):
        out.append(walk_verdict(d))
    elif d["steps_to_converge"] is None:
        n = len(d["error_per_step_after_request"])
        out.append(f"did not converge to {d['target']} within {n} steps after the request; "
                   f"every step physically valid")
    else:
        out.append(f"converged to {d['target']} {d['steps_to_converge']} steps after the "
                   f"request, every step physically valid")
    return "\n".join(out)


def gait_list(d: dict) -> str:
    rows = [[g["name"], g["source"], f"{g['step_length']:.4f}", f"{g['step_duration']:.4f}",
             f"{g['speed']:.4f}"] for g in d["gaits"]]
    return table(["name", "source", "L [m]", "T [s]", "v [m/s]"], rows) + \
        f"\n{len(rows)} gaits, by step length"


def gait_check(d: dict) -> str:
    keys = ("step_length", "step_width", "step_duration", "speed", "residual_fixed_point",
            "peak_torque", "min_normal_force", "max_friction_ratio", "swing_clearance")
    rows = [[k, number(d.get(k), ".4g")] for k in keys]
    ev = ", ".join(f"{re:+.4f}{im:+.4f}j" for re, im in d["eigenvalues_open_loop"])
    verdict = "physically valid" if d["physically_valid"] else \
        "NOT physically valid: " + "; ".join(d["violations"])
    return "\n".join([table(["quantity", "value"], rows),
                      f"open-loop eigenvalues: {ev}",
                      f"gait {d['gait']} ({d['source']}): its own step is {verdict}"])


def gains(d: dict) -> str:
    rows = []
    for n, ev in d["eigenvalues"].items():
        rows.append([n, "  ".join(f"{re:+.4f}{im:+.4f}j" for re, im in ev),
                     f"{d['spectral_radius'][n]:.4f}", number(d["gain_norms"].get(n), ".4g")])
    out = [f"gait {d['gait']}, {d['dlqr']} DLQR, engine {d.get('engine', 'rigid')}: three "
           f"largest eigenvalues of A - F K",
           table(["gain", "eigenvalues", "|lambda|max", "|K|"], rows)]
    if d.get("orbit"):
        o = d["orbit"]
        offset = float(np.linalg.norm(o.get("beta_offset", np.zeros(1))))
        out.append(f"the engine's orbit ({o.get('found_by') or 'Newton'}): "
                   f"{o['distance_to_x_star']:.4g} from x*, "
                   + (f"offset |beta*| = {offset:.3g} rad, " if offset else "") +
                   f"Newton residual {o['residual']:.1e} in {o['newton_iterations']} "
                   f"iterations, {o['reachable_directions']} reachable directions, A agrees "
                   f"between difference steps to {o['jacobian_step_check']:.1e}")
    out.append("the gains K1..K4 themselves (6 x 16 each) in --json" +
               (f"; saved to {d['library']}" if d.get("library") else ""))
    stable = all(r < 1.0 for n, r in d["spectral_radius"].items() if n != "none")
    out.append("every gain stabilizes the linearized map" if stable else
               "NOT every gain stabilizes the linearized map")
    return "\n".join(out)


def transition_design(d: dict) -> str:
    xi = ", ".join(f"{v:+.4f}" for v in d["xi"])
    out = [f"xi = [{xi}], xi'xi = {d['cost']:.4f}; final-state error (26) "
           f"{d['final_state_error']:.4g} (delta {d['delta']:g}), peak torque "
           f"{number(d['peak_torque'], '.4f')} N m (bound {number(d['torque_bound'], '.4f')}); "
           f"SLSQP: {d['iterations']} iterations, {d['evaluations']} evaluations in "
           f"{d['seconds']:.1f} s, "
           + ("converged" if d["converged"] else f"NOT converged ({d['optimizer_message']})")]
    out.append(f"{d['from']} -> {d['to']}: feasible" if d["feasible"] else
               f"{d['from']} -> {d['to']}: NOT feasible: " + "; ".join(d["why_infeasible"]))
    return "\n".join(out)


def robustness(d: dict) -> str:
    out = []
    for m in d["maps"]:
        out.append(f"{m['gait']}, {m['policy']}: fraction of {m['per_size'][0]['samples']} "
                   f"starts per size that converge with every step valid")
        rows = [[f"{p['size']:.3f}", f"{p['fraction_converged']:.2f}", p["converged"],
                 p["falls"], p["constraint_violations"], p["unconverged"],
                 number(p["median_steps_to_converge"], "g")] for p in m["per_size"]]
        out.append(table(["size", "fraction", "converged", "fell", "broke", "unconverged",
                          "median steps"], rows))
    worst = min((p["fraction_converged"] for m in d["maps"] for p in m["per_size"]), default=1)
    out.append(f"{len(d['maps'])} map(s); the lowest fraction converging is {worst:.2f}")
    return "\n".join(out)


def sweep(d: dict) -> str:
    out = []
    names = d["names"]
    for policy, cells in d["by_policy"].items():
        rows = [[*[f"{c['point'][n]:+.4g}" for n in names], f"{c['fraction_converged']:.2f}",
                 c["converged"], c["falls"], c["constraint_violations"], c["unconverged"],
                 number(c["median_steps_to_converge"], "g"),
                 number(c["median_orbit_distance"], ".3g"), c["first_failure"] or "-"]
                for c in cells]
        out.append(f"{d['gait']}, {policy}:")
        out.append(table([*names, "fraction", "conv", "fell", "broke", "unconv", "steps",
                          "orbit dist", "first failure"], rows))
    out.append(f"{len(d['by_policy'])} policies over {len(d['points'])} points; "
               + "; ".join(f"{p}: converges at {sum(c['fraction_converged'] == 1 for c in cs)}"
                           f" of {len(cs)} points" for p, cs in d["by_policy"].items()))
    return "\n".join(out)


def tradeoff(d: dict) -> str:
    rows = []
    for r in d["results"]:
        pol = r["policy"] + (f" e={r['epsilon']:g}" if "epsilon" in r else "")
        rows.append([pol, f"{r['size']:.3f}", r["direction"], number(r["steps_to_converge"], "g"),
                     number(r["excess_effort"], ".4f"), f"{r['peak_torque']:.2f}",
                     f"{r['peak_deviation']:.3f}", "yes" if r["physically_valid"] else "NO"])
    n_ok = sum(1 for r in d["results"] if r["physically_valid"] and r["steps_to_converge"])
    return "\n".join([f"{d['gait']}, {d['dlqr']} DLQR, first {d['window_steps']} steps; nominal "
                      f"walking effort {d['nominal_effort']:.2f} N^2 m^2 s",
                      table(["policy", "size", "dir", "steps", "excess", "peak u", "peak dev",
                             "valid"], rows),
                      f"{n_ok} of {len(rows)} walks converge with every step valid"])


def added_gait(d: dict) -> str:
    rows = [f"gait {d['name']}: L = {d['step_length']:.4f} m, T = {d['step_duration']:.4f} s, "
            f"v = {d['speed']:.4f} m/s, J = {d['cost']:.2f}; neighbours {d['neighbours']}"]
    for n, g in d["zero_dynamics_gap"].items():
        rows.append(f"  zero dynamics vs {n}: |dq2| {g['q2']:.4f}, |dtheta_dot| "
                    f"{g['theta_dot']:.4f}, |ddq2| {g['dq2']:.4f}"
                    f"{'' if g['within_band'] else '  (outside the band of the library spec)'}")
    for t in d["transitions"]:
        rows.append(f"  {t['from']} -> {t['to']}: " + ("feasible" if t["feasible"] else
                    "INFEASIBLE (never walked): " + "; ".join(t["why"])))
    rows.append(f"written to {d['library']}" + ("; connected both ways" if d["connected"] else
                "; NOT connected: no feasible one-step transition leads to it and back"))
    return "\n".join(rows)


def generic(d: dict) -> str:
    """Any other result: one line per key."""
    return "\n".join(f"{k}: {v}" for k, v in plain(d).items())
