"""Size and speed of the CasADi ABA twin versus pin.aba, for crane chains of 1, 5 and 10 rope links.

Chain: gantry (prismatic x) -> trolley (prismatic y) -> rope link 0 -> hoist (prismatic -z) ->
rope links 1..N-1, each rope link a revolute pair (-y, +x): nv = 3 + 2 N.

Columns: SX instruction counts of the ABA and of its Jacobian d a / d(q, v, tau); time per call of
pin.aba from Python, of the SX Function called from Python (casadi VM, includes the Python call
overhead), of the same after ``Function.expand`` (a no-op for an SX Function, kept to show it),
amortised in-VM time via ``Function.map`` over 1000 states (no Python overhead), and of C code
generated and compiled with ``gcc -O1`` by :func:`crane_pin.symbolic.compile_function`
(again from Python and amortised with ``map``). The 10-link Jacobian is not compiled: gcc needs
minutes and GBs of RAM for its ~330k instructions.
Second table: the crane twin ``casadi_crane_dynamics`` of every shipped crane versus the numeric
``CraneDynamics.rhs``. Writes benchmarks/results/symbolic_aba.json.
"""

from __future__ import annotations

import json
import sys
import tempfile
import timeit
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_symbolic_aba import crane_chain_urdf  # noqa: E402

from crane_pin.description.shipped import shipped_crane_names  # noqa: E402
from crane_pin.dynamics import CraneDynamics  # noqa: E402
from crane_pin.model import load  # noqa: E402
from crane_pin.symbolic import casadi_crane_dynamics, compile_function, symbolic_aba  # noqa: E402


def _per_call_us(fn, number: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=3)) / number * 1e6


def _compiled(f: ca.Function, workdir: Path) -> ca.Function:
    return compile_function(f, cache_dir=workdir)


def measure_twin(name: str, workdir: Path) -> dict:
    crane = load(name)
    dyn = CraneDynamics(crane)
    f = casadi_crane_dynamics(crane)
    x, u, w = ca.SX.sym("x", f.size1_in(0)), ca.SX.sym("u", f.size1_in(1)), ca.SX.sym("w", 2)
    jac = ca.Function("twin_jac", [x, u, w], [ca.jacobian(f(x, u, w), ca.vertcat(x, u))])
    rng = np.random.default_rng(0)
    xn = np.concatenate([crane.q0 + rng.uniform(-0.1, 0.1, crane.nq),
                         rng.uniform(-0.5, 0.5, crane.nv)])
    un, wn = rng.uniform(-100, 100, f.size1_in(1)), np.array([8.0, -3.0])
    f_c = _compiled(f, workdir)
    batch = 1000
    f_map, f_c_map = f.map(batch), f_c.map(batch)
    X, U, W = (np.tile(a, (batch, 1)).T for a in (xn, un, wn))
    row = {
        "crane": name, "nv": crane.nv, "drag_bodies": len(crane.drag_bodies),
        "twin_instructions": f.n_instructions(), "jacobian_instructions": jac.n_instructions(),
        "numeric_rhs_python_us": _per_call_us(lambda: dyn.rhs(0.0, xn, un, wn), 1000),
        "sx_python_us": _per_call_us(lambda: f(xn, un, wn), 1000),
        "compiled_c_python_us": _per_call_us(lambda: f_c(xn, un, wn), 1000),
        "sx_vm_map_us": _per_call_us(lambda: f_map(X, U, W), 5) / batch,
        "compiled_c_map_us": _per_call_us(lambda: f_c_map(X, U, W), 5) / batch,
        "jacobian_sx_python_us": _per_call_us(lambda: jac(xn, un, wn), 300),
    }
    return row


def measure(n_links: int, workdir: Path) -> dict:
    model = pin.buildModelFromXML(crane_chain_urdf(n_links, hoist_after=0))
    data = model.createData()
    f = symbolic_aba(model)
    q, v, tau = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv), ca.SX.sym("tau", model.nv)
    fext = ca.SX.sym("fext", 6, model.njoints - 1)
    a = f(q, v, tau, fext)
    jac = ca.Function("aba_jac", [q, v, tau, fext], [ca.jacobian(a, ca.vertcat(q, v, tau))])

    rng = np.random.default_rng(0)
    qn, vn, taun = rng.uniform(-1, 1, model.nq), rng.uniform(-1, 1, model.nv), rng.uniform(
        -10, 10, model.nv)
    fn = rng.uniform(-1, 1, (6, model.njoints - 1))
    forces = pin.StdVec_Force()
    for j in range(model.njoints):
        forces.append(pin.Force.Zero() if j == 0 else pin.Force(fn[:, j - 1]))
    fx = f.expand()
    batch = 1000
    fmap = f.map(batch)
    Q, V, T = np.tile(qn, (batch, 1)).T, np.tile(vn, (batch, 1)).T, np.tile(taun, (batch, 1)).T
    F = np.tile(fn, (1, batch))
    f_c = _compiled(f, workdir)
    f_c_map = f_c.map(batch)
    jac_c = _compiled(jac, workdir) if n_links <= 5 else None
    assert np.allclose(np.asarray(f_c(qn, vn, taun, fn)).ravel(),
                       pin.aba(model, data, qn, vn, taun, forces), rtol=1e-10, atol=1e-10)
    return {
        "rope_links": n_links, "nv": model.nv,
        "aba_instructions": f.n_instructions(), "jacobian_instructions": jac.n_instructions(),
        "pin_aba_python_us": _per_call_us(lambda: pin.aba(model, data, qn, vn, taun, forces),
                                          2000),
        "sx_python_us": _per_call_us(lambda: f(qn, vn, taun, fn), 1000),
        "sx_expanded_python_us": _per_call_us(lambda: fx(qn, vn, taun, fn), 1000),
        "sx_vm_map_us": _per_call_us(lambda: fmap(Q, V, T, F), 5) / batch,
        "compiled_c_python_us": _per_call_us(lambda: f_c(qn, vn, taun, fn), 1000),
        "compiled_c_map_us": _per_call_us(lambda: f_c_map(Q, V, T, F), 5) / batch,
        "jacobian_sx_python_us": _per_call_us(lambda: jac(qn, vn, taun, fn), 300),
        "jacobian_compiled_c_python_us": (
            _per_call_us(lambda: jac_c(qn, vn, taun, fn), 300) if jac_c is not None else None),
    }


def _print_table(rows: list[dict]) -> None:
    keys = list(rows[0])
    print(" | ".join(keys))
    for r in rows:
        print(" | ".join(f"{r[k]:.2f}" if isinstance(r[k], float) else str(r[k]) for k in keys),
              flush=True)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        aba_rows = [measure(n, Path(tmp)) for n in (1, 5, 10)]
        _print_table(aba_rows)
        twin_rows = [measure_twin(name, Path(tmp)) for name in shipped_crane_names()]
        _print_table(twin_rows)
    out = Path(__file__).parent / "results" / "symbolic_aba.json"
    out.write_text(json.dumps({"aba": aba_rows, "crane_twin": twin_rows}, indent=2))


if __name__ == "__main__":
    main()
