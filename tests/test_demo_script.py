"""scripts/demo.sh's control flow (``make demo`` / ``make paper``) with a recording ``flap``.

The stages themselves are tested where they live; what only the script decides is which stages
run, in which order, on which inputs, and which it skips. ``FLAP`` points the script at a small
stand-in that records its arguments and writes the files a later stage or stamp reads. (A real
``make paper`` is 3 million flights; ``make paper`` from a fresh state once failed at its first
line, unnoticed, because nothing ran the script's paper branch.)
"""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

FAKE = r"""
import json, os, sys
from pathlib import Path
args = sys.argv[1:]
with open(os.environ['FAKE_FLAP_LOG'], 'a') as f:
    f.write(json.dumps(args) + '\n')
out = Path(args[args.index('--out') + 1]) if '--out' in args else None
cmd = args[0]
if cmd == os.environ.get('FAKE_FLAP_FAIL'):
    sys.exit(1)
if cmd == 'optimize':
    runs = 3 if 'paper.yaml' in args[args.index('--config') + 1] else 1
    (out / 'experiment.json').write_text('{}')
    for exp in ('max_speed', 'min_speed'):
        for k in range(runs):
            d = out / exp / f'run{k}'
            d.mkdir(parents=True)
            (d / 'front.csv').write_text(f'{exp} {k}\n')
            (d / 'run.json').write_text('{"status": "complete"}')
elif cmd == 'publish':
    to = Path(args[args.index('--to') + 1])
    for front in sorted(Path(args[1]).glob('*/run*/front.csv')):
        d = to / front.parent.parent.name / front.parent.name
        d.mkdir(parents=True, exist_ok=True)
        for name in ('front.csv', 'run.json'):
            (d / name).write_text((front.parent / name).read_text())
        (d / 'evaluations.json').write_text('{}')
elif cmd in ('families', 'analyze', 'calibrate') and out is not None:
    out.mkdir(parents=True, exist_ok=True)
    (out / ('families.csv' if cmd == 'families' else 'model.yaml')).write_text('x\n')
"""


def _run(tmp_path: Path, *args: str, fail: str = '') -> list[list[str]]:
    fake = tmp_path / 'flap'
    fake.write_text(f'#!{sys.executable}\n{FAKE}')
    fake.chmod(0o755)
    log = tmp_path / 'calls.jsonl'
    log.write_text('')
    env = dict(os.environ, FLAP=str(fake), FAKE_FLAP_LOG=str(log),
               FLAP_OUT=str(tmp_path / 'out'), FLAP_PUBLISHED=str(tmp_path / 'pub'),
               ROS_DOMAIN_ID='7', FAKE_FLAP_FAIL=fail)
    done = subprocess.run(['bash', str(ROOT / 'scripts' / 'demo.sh'), *args], env=env,
                          capture_output=True, text=True, timeout=120)
    assert (done.returncode != 0) == bool(fail), done.stdout[-2000:] + done.stderr[-2000:]
    return [json.loads(line) for line in log.read_text().splitlines()]


def _first(calls: list[list[str]], cmd: str) -> list[str]:
    return next(c for c in calls if c[0] == cmd)


def test_paper_mode_from_a_fresh_state_publishes_the_runs_and_works_from_them(tmp_path):
    calls = _run(tmp_path, '--paper')
    names = [c[0] for c in calls]
    out, pub = str(tmp_path / 'out'), str(tmp_path / 'pub')
    assert 'families' not in names  # the paper's protocol starts at random
    opt = _first(calls, 'optimize')
    assert opt[opt.index('--config') + 1].endswith('config/paper.yaml')
    assert '--seed-gaits' not in opt
    assert _first(calls, 'publish')[1:] == [f'{out}/optimize', '--to', pub]
    assert names.index('optimize') < names.index('publish') < names.index('extend')
    assert _first(calls, 'extend')[1] == pub  # the later stages read the published runs
    assert _first(calls, 'analyze')[1:3] == [pub, f'{out}/extend']
    reports = [c for c in calls if c[0] == 'report']
    assert reports[-1][reports[-1].index('--published') + 1] == pub
    assert reports[-1][reports[-1].index('--out') + 1] == f'{pub}/REPORT.md'
    assert len(list((tmp_path / 'pub').glob('*/run*/evaluations.json'))) == 6
    # 3 million evaluations shared would be another 5 h: the paper's baseline has a fixed budget
    base = _first(calls, 'baseline')
    assert base[base.index('--evaluations') + 1] == '12000'


def test_paper_mode_runs_from_published_runs_alone(tmp_path):
    for exp in ('max_speed', 'min_speed'):
        for k in range(3):
            d = tmp_path / 'pub' / exp / f'run{k}'
            d.mkdir(parents=True)
            for name in ('front.csv', 'run.json', 'evaluations.json'):
                (d / name).write_text('{}')
    calls = _run(tmp_path, '--paper')
    names = [c[0] for c in calls]
    assert 'optimize' not in names and 'resume' not in names and 'publish' not in names
    assert _first(calls, 'extend')[1] == str(tmp_path / 'pub')


def test_demo_mode_seeds_a_min_speed_run_with_the_families_and_skips_what_is_up_to_date(tmp_path):
    calls = _run(tmp_path)
    names = [c[0] for c in calls]
    out = str(tmp_path / 'out')
    assert names[0] == 'families' and 'publish' not in names
    opt = _first(calls, 'optimize')
    assert opt[opt.index('--seed-gaits') + 1] == f'{out}/families/families.csv'
    assert opt[opt.index('--seed-experiments') + 1] == 'min_speed'
    assert opt[opt.index('--seed-mode') + 1] == 'extra_run'  # beside an unseeded min_speed
    assert _first(calls, 'extend')[1] == f'{out}/optimize'
    assert '--evaluations' not in _first(calls, 'baseline')  # the evaluations NSGA-II spent
    memory = [c for c in calls if c[0] == 'memory']
    assert len(memory) == 2 and '--closed-loop' in memory[1]
    assert all('--published' not in c for c in calls if c[0] == 'report')
    for stage in ('fly', 'fly_uncalibrated', 'fly_closed', 'transitions',
                  'transitions_closed', 'memory', 'memory_closed', 'front_check'):
        assert (tmp_path / 'out' / stage / '.stamp').is_file(), stage
    # the two schedules fly side by side, in two domains picked at once
    schedules = [c for c in calls if c[0] == 'fly' and '--schedule' in c]
    assert len(schedules) == 2
    assert len({c[c.index('--domain-id') + 1] for c in schedules}) == 2
    again = _run(tmp_path)  # every stage's inputs unchanged: only the report runs
    assert [c[0] for c in again] == ['report']


def test_a_new_model_from_the_analysis_reruns_the_stages_that_fly_it(tmp_path):
    """The analysis can write another model from the same runs (its own code changed, a stage
    rerun by hand): calibration and every flight stage fly it, the front stages do not rerun."""
    _run(tmp_path)
    (tmp_path / 'out' / 'analysis' / 'model.yaml').write_text('another model\n')
    again = [c[0] for c in _run(tmp_path)]
    assert again[:2] == ['calibrate', 'fly'] and 'baseline' not in again, again
    assert again.count('fly') == 5 and again.count('memory') == 2 and again[-1] == 'report'


def test_a_failed_stage_beside_others_fails_the_pipeline_and_keeps_what_the_others_did(tmp_path):
    """The memory stages run beside the two schedules: their failure stops the script before
    the report, and the schedules' finished stages are kept (stamped, not flown again)."""
    calls = _run(tmp_path, fail='memory')
    assert 'report' not in [c[0] for c in calls]
    for stage in ('transitions', 'transitions_closed'):
        assert (tmp_path / 'out' / stage / '.stamp').is_file(), stage
    assert not (tmp_path / 'out' / 'memory' / '.stamp').exists()
    again = [c[0] for c in _run(tmp_path)]
    assert again == ['memory', 'memory', 'report'], again
