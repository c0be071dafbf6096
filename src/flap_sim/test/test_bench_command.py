"""``flap bench``: its bad input refused, its two configurations timed in turn."""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
import pytest

from flap_sim import commands
from flap_sim.core.protocol import EvaluationProtocol


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    commands.register_bench(parser.add_subparsers())
    return parser.parse_args(['bench', *argv])


@pytest.mark.parametrize(('argv', 'message'), [
    (('--repeats', '0'), r'repeats=0 outside the allowed range \[1, 1000\]'),
    (('--population', '0'), r'population=0 outside the allowed range \[1, 100000\]'),
    (('--cores', '-1'), r'cores=-1 outside the allowed range \[1, '),
])
def test_bench_refuses_bad_input_naming_the_field(argv: tuple[str, ...], message: str) -> None:
    args = _args(*argv)
    with pytest.raises(ValueError, match=message):
        args.func(args)


def test_the_two_configurations_are_timed_in_turn(monkeypatch: pytest.MonkeyPatch) -> None:
    """A slow spell of a shared host must weigh on both configurations: the default and the
    previous one alternate, each repeat a pair (the real evaluations, their order recorded)."""
    order: list[float] = []
    real = commands._timed

    def spy(genes, protocol, cores, kernel, precision):  # noqa: ANN001, ANN202
        order.append(protocol.dt_s)
        return real(genes, protocol, cores, kernel, precision)

    monkeypatch.setattr(commands, '_timed', spy)
    default = EvaluationProtocol(duration_s=0.2, window_s=0.1)
    previous = replace(default, dt_s=commands.PREVIOUS_DT_S)
    genes = np.repeat(np.array([commands.parse_gait([])]), 3, axis=0)
    walls, prev_walls, sim_s, prev_sim_s = commands._interleaved(genes, default, previous, 1, 3)
    assert order == [default.dt_s, previous.dt_s] * 3
    assert len(walls) == len(prev_walls) == 3 and min(walls + prev_walls) > 0.0
    assert sim_s == prev_sim_s == pytest.approx(3 * 0.2)
