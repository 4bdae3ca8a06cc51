"""Symbolic derivation of the 3-DOF helicopter mechanical model and its code generation.

The equations of motion come from the geometry of Section II of seed 000 (and §4 of the
reference-benchmark spec) through :mod:`sympy.physics.mechanics`: frames, points, particles
and the Lagrangian. Nothing is typed by hand. :func:`generate_source` turns them into the
numba module ``_eom_generated.py`` (committed); ``python -m helilab.plants.quanser3dof.derive``
rewrites it, and a test checks that regenerating gives the same text.

Geometry (inertial Z up, gravity -Z): the travel frame A is N rotated by lambda about N.z;
the arm frame E is A rotated by -epsilon about A.y; the pitch body frame P is E rotated by
theta about E.x, with origin at (l2, 0, 0) of E. Point masses: counterweight m1 at
(-l1, 0, -d1) of E, ``m_axis`` at the P origin, ``m_rotor`` at each rotor (0, +-l3, -d2) of P.
Thrusts f1 (front, +l3) and f2 (back) act along +P.z at the rotors; each rotor adds a drag
torque k_gamma_f * f_i about P.z. Joint viscous friction and optional lock springs enter
as generalised forces.
"""

from __future__ import annotations

from pathlib import Path

import sympy as sp
from sympy.physics import mechanics as me
from sympy.printing.pycode import PythonCodePrinter

#: Order of the numeric parameter vector of the generated module.
PARAM_ORDER = ("l1", "l2", "l3", "d1", "d2", "m1", "m_axis", "m_rotor", "r_lambda", "r_eps",
               "r_theta", "k_gamma_f", "g", "k_lock_lambda", "k_lock_eps", "k_lock_theta",
               "lambda_eq", "eps_eq", "theta_eq")


def derive() -> dict[str, sp.Expr | sp.Matrix]:
    """Return mass matrix, forcing, energies and symbols of the mechanical model."""
    q = me.dynamicsymbols("lam eps th")
    qd = [me.dynamicsymbols(f"{n}", 1) for n in ("lam", "eps", "th")]
    syms = sp.symbols(" ".join(PARAM_ORDER), real=True)
    p = dict(zip(PARAM_ORDER, syms, strict=True))
    f1, f2 = sp.symbols("f1 f2", real=True)
    lam, eps, th = q

    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (lam, N.z))
    E = A.orientnew("E", "Axis", (-eps, A.y))
    P = E.orientnew("P", "Axis", (th, E.x))
    O = me.Point("O")
    O.set_vel(N, 0)
    pivot = O.locatenew("pivot", p["l2"] * E.x)
    cw = O.locatenew("cw", -p["l1"] * E.x - p["d1"] * E.z)
    r1 = pivot.locatenew("r1", p["l3"] * P.y - p["d2"] * P.z)
    r2 = pivot.locatenew("r2", -p["l3"] * P.y - p["d2"] * P.z)
    for pt in (pivot, cw, r1, r2):
        pt.set_vel(N, pt.pos_from(O).dt(N))

    bodies = [me.Particle("cw", cw, p["m1"]), me.Particle("axis", pivot, p["m_axis"]),
              me.Particle("rotor1", r1, p["m_rotor"]), me.Particle("rotor2", r2, p["m_rotor"])]
    for b in bodies:
        b.potential_energy = b.mass * p["g"] * b.point.pos_from(O).dot(N.z)
    L = me.Lagrangian(N, *bodies)
    loads = [(r1, f1 * P.z), (r2, f2 * P.z), (P, p["k_gamma_f"] * (f1 + f2) * P.z)]
    lm = me.LagrangesMethod(L, q, forcelist=loads, frame=N)
    lm.form_lagranges_equations()

    # Joint friction and lock springs: generalised forces on each coordinate.
    damp = sp.Matrix([p["r_lambda"] * qd[0], p["r_eps"] * qd[1], p["r_theta"] * qd[2]])
    lock = sp.Matrix([p["k_lock_lambda"] * (lam - p["lambda_eq"]),
                      p["k_lock_eps"] * (eps - p["eps_eq"]),
                      p["k_lock_theta"] * (th - p["theta_eq"])])
    M = lm.mass_matrix
    F = lm.forcing - damp - lock

    kinetic = sum(me.kinetic_energy(N, b) for b in bodies)
    potential = sum(b.potential_energy for b in bodies)
    # Plain symbols for code generation.
    qs = sp.symbols("q0 q1 q2", real=True)
    ws = sp.symbols("w0 w1 w2", real=True)
    sub = {qd[i]: ws[i] for i in range(3)}
    sub.update({q[i]: qs[i] for i in range(3)})

    # sin/cos of the angles become plain symbols: the generated code evaluates each once.
    trig = {}
    for i in range(3):
        trig[sp.sin(qs[i])] = sp.Symbol(f"s{i}", real=True)
        trig[sp.cos(qs[i])] = sp.Symbol(f"k{i}", real=True)

    def plain(e):
        return sp.expand(me.msubs(e, sub)).subs(trig)

    return {"M": M.applyfunc(plain), "F": F.applyfunc(plain), "T": plain(kinetic),
            "V": plain(potential), "q": qs, "w": ws, "p": syms, "f": (f1, f2)}


def _lines(assignments, exprs, names) -> list[str]:
    printer = PythonCodePrinter({"fully_qualified_modules": False,
                                                     "standard": "python3"})
    out = [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in assignments]
    out += [f"    {n} = {printer.doprint(e)}" for n, e in zip(names, exprs, strict=True)]
    return [line.replace("math.", "np.") for line in out]


def _header(d) -> list[str]:
    lines = [f"    {n} = p[{i}]" for i, n in enumerate(PARAM_ORDER)]
    lines += [f"    q{i} = x[{i}]" for i in range(3)] + [f"    w{i} = x[{3 + i}]" for i in range(3)]
    lines += [f"    s{i} = sin(q{i})" for i in range(3)] + [f"    k{i} = cos(q{i})" for i in range(3)]
    return lines


def generate_source() -> str:
    """Render the numba module with ``mass_forcing`` and ``energy``."""
    d = derive()
    M, F = d["M"], d["F"]
    m_exprs = [M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2]]
    f_exprs = [F[0], F[1], F[2]]
    repl, reduced = sp.cse(m_exprs + f_exprs, symbols=sp.numbered_symbols("c"), optimizations=None)
    body = _lines(repl, reduced, ["M00", "M01", "M02", "M11", "M12", "M22", "F0", "F1", "F2"])
    repl_e, red_e = sp.cse([d["T"], d["V"]], symbols=sp.numbered_symbols("e"))
    body_e = _lines(repl_e, red_e, ["T", "V"])
    src = [
        '"""Generated by helilab.plants.quanser3dof.derive from the sympy model; do not edit."""',
        "",
        "from math import cos, sin",
        "",
        "from numba import njit",
        "",
        f"PARAM_ORDER = {PARAM_ORDER!r}",
        "",
        "",
        "@njit(cache=True)",
        "def mass_forcing(x, f, p):",
        '    """Unique entries of M(q) and the forcing F(q, qdot, f), with M qddot = F.',
        "",
        "    Returns (M00, M01, M02, M11, M12, M22, F0, F1, F2).",
        '    """',
        *_header(d),
        "    f1 = f[0]",
        "    f2 = f[1]",
        *body,
        "    return M00, M01, M02, M11, M12, M22, F0, F1, F2",
        "",
        "",
        "@njit(cache=True)",
        "def energy(x, p):",
        '    """Kinetic and potential energy [J] of the state x = (q, qdot)."""',
        *_header(d),
        *body_e,
        "    return T, V",
        "",
    ]
    return "\n".join(src)


GENERATED = Path(__file__).with_name("_eom_generated.py")


def main() -> None:
    """Regenerate ``_eom_generated.py``."""
    GENERATED.write_text(generate_source())
    print(f"wrote {GENERATED}")


if __name__ == "__main__":
    main()
