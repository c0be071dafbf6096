"""flap report --published: section 5 from the published tiny run (conftest.py), beside a demo."""

import json
import re
import shutil

import numpy as np
import pytest

from flap_optimizer.innovization.front import merge_fronts
from flap_optimizer.innovization.runs import discover
from flap_pipeline.report import write_report
from flap_pipeline.report_paper import FIGURES, power_spread

SPEEDS = (8, 10, 11, 13, 15, 20, 25)


def _speed_table(path, errors):
    path.mkdir(parents=True)
    rows = ['desired_mps,mean_mps,abs_error_pct,altitude_change_m']
    rows += [f'{v},{v * (1 + e / 100):.3f},{e},0.1' for v, e in zip(SPEEDS, errors, strict=True)]
    (path / 'speed_table.csv').write_text('\n'.join(rows) + '\n')


@pytest.fixture()
def report(published, tmp_path):
    """A paper pipeline directory without optimize/ (a fresh clone), its report written into
    a copy of the published directory, and a demo directory beside it."""
    source, published_dir = published
    docs = shutil.copytree(published_dir, tmp_path / 'docs')
    root = tmp_path / 'results' / 'paper'
    analysis = root / 'analysis'
    analysis.mkdir(parents=True)
    # after continuation: the runs' front carried out to 7.5 and 25 m/s
    (analysis / 'merged_front.csv').write_text(
        'speed_mps,power_w\n7.5,300\n9.0,40\n10.0,20\n18.0,60\n25.0,200\n')
    (analysis / 'summary.json').write_text(json.dumps({
        'min_power_w': 20.0, 'min_power_speed_mps': 10.0, 'speed_min_mps': 7.5,
        'speed_max_mps': 25.0, 'n_points': 5, 'gaps_mps': [[10.0, 18.0]]}))
    shutil.copyfile(source / 'max_speed' / 'run0' / 'hypervolume.png', analysis / 'front.png')
    _speed_table(root / 'fly', (0.5, 0.1, 0.2, 0.3, 6.0, 9.0, 0.4))
    _speed_table(root / 'fly_uncalibrated', (30, 6, 2, 3, 2, 12, 40))
    demo = tmp_path / 'results' / 'demo'
    shutil.copytree(source, demo / 'optimize')
    archive = demo / 'optimize' / 'min_speed' / 'run1' / 'archive.csv'
    lines = archive.read_text().splitlines(keepends=True)
    archive.write_text(''.join(lines + lines[1:3]))  # two repeated evaluations
    _speed_table(demo / 'fly_closed', (0.1,) * 7)
    out = docs / 'REPORT.md'
    return write_report(root, out, published=docs, demo=demo), docs, root, source


def _row(text, label):
    return next(line for line in text.splitlines() if line.startswith(f'| {label} |'))


def test_section_counts_every_published_run(report):
    out, docs, _, _ = report
    text = out.read_text()
    assert "## 5. The paper's protocol at full scale" in text
    for path in sorted(docs.rglob('evaluations.json')):
        counts = json.loads(path.read_text())
        label = f"{counts['experiment']}/run{counts['run']}"
        total, distinct = counts['evaluations_total'], counts['evaluations_distinct']
        assert _row(text, label).startswith(
            f"| {label} | {counts['seed']} | 3 × 12 | {total} | {distinct} "
            f'({distinct / total:.1%}) |')
    assert 'In all: 144 evaluations, 144 distinct' in text
    # section 1 falls back to the published runs when optimize/ is missing
    assert '| max_speed | 1 |' in text and 'optimize/` holds none here' in text
    assert 'nan' not in text.lower()


def test_the_three_columns_side_by_side(report):
    out, docs, _, _ = report
    text = out.read_text()
    alone = merge_fronts(discover([docs]))
    extent = f'{alone.speed_mps.min():.2f} – {alone.speed_mps.max():.2f}'
    assert _row(text, 'NSGA-II evaluations, total') == \
        '| NSGA-II evaluations, total | 144 | 146 | not given |'
    assert _row(text, 'NSGA-II evaluations, distinct') == \
        '| NSGA-II evaluations, distinct | 144 | 144 | about 200,000 per run (1,200,000) |'
    assert _row(text, 'gait-family probe evaluations').endswith('| not run | not run | none |')
    assert _row(text, 'front extent m/s, NSGA-II alone') == \
        f'| front extent m/s, NSGA-II alone | {extent} | {extent} | about 6 – 25 (Fig. 1) |'
    assert _row(text, 'front extent m/s, after continuation') == \
        '| front extent m/s, after continuation | 7.50 – 25.00 | not run | – |'
    assert _row(text, 'minimum power, after continuation').startswith(
        '| minimum power, after continuation | 20.00 W at 10.00 m/s |')
    assert _row(text, 'points slower / faster, after continuation').startswith(
        '| points slower / faster, after continuation | 2 / 2 |')
    assert _row(text, 'gaps in the front m/s, after continuation').startswith(
        '| gaps in the front m/s, after continuation | 10.00 – 18.00 |')
    assert _row(text, 'speeds within 5 %, open loop, calibrated') == \
        '| speeds within 5 %, open loop, calibrated | 5/7 | not run | – |'
    assert _row(text, 'speeds within 5 %, open loop, uncalibrated') == \
        '| speeds within 5 %, open loop, uncalibrated | 3/7 | not run | 3/7 (open loop) |'
    assert _row(text, 'speeds within 5 %, closed loop') == \
        '| speeds within 5 %, closed loop | not run | 7/7 | – |'
    assert '\n| 8 | 0.5 | 30.0 | not run | not run | not run | 0.1 | 27 |\n' in text
    assert 'After continuation: 7.50 – 25.00 m/s, 5 points; meets the target span' in text
    assert (f'The continuation added {alone.speed_mps.max():.2f} – 25.00 m/s at the fast '
            'end.') in text
    assert f'The NSGA-II runs alone: {extent} m/s' in text


def test_figures_are_drawn_and_every_link_stays_inside_the_report_folder(report):
    out, docs, root, _ = report
    text = out.read_text()
    links = re.findall(r'^!\[[^\]]*\]\(([^)]+)\)$', text, flags=re.MULTILINE)
    for name in FIGURES.values():
        assert f'figures/{name}' in links
        assert (docs / 'figures' / name).stat().st_size > 10_000
    for link in links:
        target = (out.parent / link).resolve()
        assert target.is_file() and target.is_relative_to(docs.resolve()), link
    # a figure of the pipeline directory is copied beside the report, not linked into results/
    assert 'figures/analysis_front.png' in links
    assert (docs / 'figures' / 'analysis_front.png').read_bytes() == \
        (root / 'analysis' / 'front.png').read_bytes()


def test_without_published_runs_the_section_says_so(tmp_path):
    root = tmp_path / 'results'
    root.mkdir()
    text = write_report(root, published=tmp_path / 'nothing').read_text()
    assert 'No published runs under' in text
    assert '## 5.' not in write_report(root).read_text()


def test_power_spread_separates_the_cheap_and_the_costly_half():
    speed = np.linspace(10.0, 20.0, 30)
    power = 20.0 + (speed - 10.0) ** 2
    assert power_spread([(speed, power), (speed, power.copy())]) == (0.0, 0.0)
    costlier = np.where(power > np.median(power), power * 1.2, power)
    assert power_spread([(speed, power), (speed, costlier)]) == (0.0, pytest.approx(0.2))
    assert power_spread([(speed, power)]) is None  # one run: no spread
    assert power_spread([(speed, power), (speed + 20.0, power)]) is None  # nothing in common
