"""The lane kernel's shape that its compile time and its speed rest on (``lanes.py``'s docstring).

numba inlines an ``inline='always'`` function by copying its IR into every call site, and those
copies were most of the kernel's compile (a cold warm-up 106-124 s with four copies of ``_derivs``
and of ``_kin``, 49-58 s with one of each and the refill's, host E).
Its loops vectorize because every row they touch is a compile-time constant: a stage-dependent
row of the kinematics cost 20-25 % of the engine's speed. Neither shows in a result (the bits
are the same), so they are checked here, in the source.
"""

from __future__ import annotations

import ast
import inspect

from flap_sim.core import lanes


def _calls(name: str) -> list[ast.Call]:
    tree = ast.parse(inspect.getsource(lanes._run_worker.py_func))
    return [node for node in ast.walk(tree)
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == name]


def test_an_rk4_step_inlines_one_copy_of_the_stage_derivative() -> None:
    assert len(_calls('_derivs')) == 1


def test_the_kinematics_are_inlined_twice_a_stage_and_a_refill() -> None:
    assert len(_calls('_kin')) == 2


def test_every_row_the_stage_derivative_reads_or_writes_is_a_module_constant() -> None:
    (call,) = _calls('_derivs')
    rows = call.args[1:4]  # state, kinematics, derivative
    assert all(isinstance(arg, ast.Name) for arg in rows), ast.dump(call)
    names = [arg.id for arg in rows if isinstance(arg, ast.Name)]
    assert names == ['R_YT', 'R_K', 'R_KD']
    assert all(isinstance(getattr(lanes, n), int) for n in names)
    for kin in _calls('_kin'):  # the stage's rows, or the refill's scratch set
        assert isinstance(kin.args[1], ast.Name) and kin.args[1].id in ('R_K', 'R_KN')
