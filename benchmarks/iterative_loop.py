#!/usr/bin/env python
"""Cost of ``algorithm = "gauss-seidel-iterative"`` on the paper loop, against plain Gauss-Seidel.

    python benchmarks/iterative_loop.py [--stop-time 20] [--repeat 3]

Prints the median microseconds per macro-step over ``--repeat`` runs of:

1. the paper scenario under ``gauss-seidel`` and under ``gauss-seidel-iterative``.  The paper's
   loop has no algebraic loop (the plant's outputs are its state, with no direct feedthrough),
   so the iterative schedule is the plain one; the line says whether the results are bitwise
   equal;
2. the same scenario with the controller-plant pair iterated as if it were an algebraic loop
   (the plan's loop detection is replaced for this line only): every macro-step saves both FMU
   states, steps both, and repeats from the saved states until the wrench and the pose change by
   at most the tolerance.  That is the cost of iterating the paper loop, with the iterations per
   step and the largest change of e_d against plain Gauss-Seidel (the coupling becomes implicit:
   the controller acts on the pose at the end of the step);
3. a loop of two C Gains (``tests/cfmus``, if a C compiler is found), a true algebraic loop.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "fmu_sources")]

import numpy as np  # noqa: E402

from cosim.build import ensure_built  # noqa: E402
from cosim.cli import SCENARIOS  # noqa: E402
from cosim.engine.master import plan as plan_module  # noqa: E402
from cosim.engine.master import run  # noqa: E402
from cosim.engine.system import load_system  # noqa: E402


def timed(system, repeat: int):
    """(median us per macro-step, last result)."""
    us, r = [], None
    for _ in range(repeat):
        r = run(system)
        us.append(r.timings["loop"] / r.steps * 1e6)
    return statistics.median(us), r


def forced_loop(members):
    """A stand-in for :func:`plan.algebraic_loops` that reports ``members`` as the one loop."""
    def loops(res, order):
        return [[m for m in order if m in members]]
    return loops


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    fmus = ensure_built()
    paper = load_system(SCENARIOS / "paper.toml", {"system.stop_time": args.stop_time}, fmu_dir=fmus)
    gs_us, gs = timed(paper, args.repeat)
    it_sys = paper.replace(algorithm="gauss-seidel-iterative", tolerance=1e-10, max_iterations=20)
    it_us, it = timed(it_sys, args.repeat)
    same = gs.data.tobytes() == it.data.tobytes()
    print(f"paper, {args.stop_time:g} s at {paper.step:g} s ({gs.steps} steps), median of {args.repeat}:")
    print(f"  gauss-seidel                         {gs_us:8.1f} us/step")
    print(f"  gauss-seidel-iterative (no loop)     {it_us:8.1f} us/step  ({it_us / gs_us:.2f}x; results "
          f"{'bitwise equal' if same else 'DIFFERENT'})")
    original = plan_module.algebraic_loops
    plan_module.algebraic_loops = forced_loop({"controller", "plant"})
    try:
        f_us, f = timed(it_sys, args.repeat)
    finally:
        plan_module.algebraic_loops = original
    st = f.iterations["loop0"]
    de = float(np.max(np.abs(f.data["controller.err.e_d"] - gs.data["controller.err.e_d"])))
    print(f"  controller+plant iterated as a loop  {f_us:8.1f} us/step  ({f_us / gs_us:.2f}x; {st['mean']:.2f} "
          f"iterations a step on average, at most {st['most']}; max |e_d - e_d(gauss-seidel)| = {de:.3g} m)")
    try:
        sys.path.insert(0, str(ROOT / "tests"))
        import conftest

        b = conftest.load_cfmus_build()
        if b.find_cc() is None:
            raise RuntimeError("no C compiler")
        with tempfile.TemporaryDirectory() as d:
            g2, g3 = b.build("Gain", 2, Path(d)), b.build("Gain", 3, Path(d))
            p = Path(d) / "loop.toml"
            p.write_text(f'connections = ["g1.y -> g2.u", "g2.y -> g1.u"]\n[system]\nstep = 0.001\n'
                         f'stop_time = {args.stop_time!r}\nalgorithm = "gauss-seidel-iterative"\ntolerance = 1e-12\n'
                         f'[components.g1]\nfmu = "{g2}"\n[components.g1.parameters]\noffset = 1.0\n'
                         f'[components.g2]\nfmu = "{g3}"\n')
            loop = load_system(p)
            cut_us, _ = timed(loop.replace(algorithm="gauss-seidel"), args.repeat)
            g_us, g = timed(loop, args.repeat)
            st = g.iterations["loop0"]
            err = float(np.max(np.abs(g.data["g1.y"] - 4 / 3)))
            print(f"two C Gains (FMI 2.0 and 3.0) in an algebraic loop, {g.steps} steps:")
            print(f"  gauss-seidel (loop cut)              {cut_us:8.1f} us/step")
            print(f"  gauss-seidel-iterative               {g_us:8.1f} us/step  ({g_us / cut_us:.2f}x; "
                  f"{st['mean']:.2f} iterations a step, at most {st['most']}; max |y1 - 4/3| = {err:.2g})")
    except Exception as exc:  # the C part is optional
        print(f"two C Gains: skipped ({exc})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
