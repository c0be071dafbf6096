"""All runs of an experiment spec into one output directory; ``resume`` continues them."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path

from flap_optimizer.core.backend import Backend
from flap_optimizer.core.checkpoint import CHECKPOINT_NAME
from flap_optimizer.core.config import ExperimentConfig, config_from_mapping, same_results_config
from flap_optimizer.core.runner import (
    BagWriter,
    GenerationCallback,
    Run,
    RunSummary,
    run_dir,
    run_together,
)

LOG = logging.getLogger(__name__)
SPEC_NAME = 'experiment.json'


def write_spec(out_dir: Path, config: ExperimentConfig) -> None:
    """Save the resolved spec (after command-line overrides) that ``resume`` reloads."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / SPEC_NAME
    if path.exists():
        saved = read_spec(out_dir)
        if not same_results_config(saved, config):
            raise ValueError(f'{out_dir} already holds an experiment with another config; '
                             'choose a new --out or use flap resume')
        return
    tmp = path.with_name(SPEC_NAME + '.tmp')
    tmp.write_text(json.dumps(config.to_dict(), indent=2) + '\n')
    tmp.replace(path)


def read_spec(out_dir: Path) -> ExperimentConfig:
    """The spec saved in an output directory."""
    path = Path(out_dir) / SPEC_NAME
    if not path.is_file():
        raise ValueError(f'{out_dir} holds no {SPEC_NAME}: not a flap optimize output directory')
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f'{path} is corrupt: {err}') from None
    return config_from_mapping(data)


def run_all(config: ExperimentConfig, out_dir: Path, backend: Backend, *, resume: bool = False,
            on_generation: GenerationCallback | None = None,
            should_stop: Callable[[], bool] | None = None,
            bag_writer: BagWriter | None = None) -> list[RunSummary]:
    """Run (or resume) every run of every experiment of ``config``, all in lockstep: one
    evaluation batch per generation holds every run's offspring (``runner.run_together``)."""
    out_dir = Path(out_dir)
    if not resume:
        write_spec(out_dir, config)
    else:
        check_resumable(config, out_dir)
    runs, again = [], []
    for experiment in config.runs.experiments:
        for k in config.run_indices(experiment):
            runs.append(Run(config, experiment, k, out_dir, backend, on_generation=on_generation,
                            bag_writer=bag_writer))
            again.append(resume and (run_dir(out_dir, experiment, k) / CHECKPOINT_NAME).exists())
    if should_stop is not None and should_stop():
        return []
    return run_together(runs, again, backend, should_stop)


def check_resumable(config: ExperimentConfig, out_dir: Path) -> None:
    """Validate every existing checkpoint and journal before touching any file.

    No half-resumed state: a missing, foreign, corrupt or hostile file anywhere raises one
    clear ``ValueError`` before any run directory is written."""
    from flap_optimizer.core.archive import JOURNAL_NAME, read_journal
    from flap_optimizer.core.checkpoint import load_checkpoint

    found = False
    for experiment in config.runs.experiments:
        for k in config.run_indices(experiment):
            d = run_dir(out_dir, experiment, k)
            if d.exists() and any(d.iterdir()):
                state = load_checkpoint(d / CHECKPOINT_NAME)  # raises a clear ValueError
                records = read_journal(d / JOURNAL_NAME, limit=state['journal'])
                if len(records) != state['generation']:
                    raise ValueError(f'journal {d / JOURNAL_NAME} holds {len(records)} '
                                     f'generations, its checkpoint {state["generation"]}; '
                                     'results were left untouched')
                found = True
    if not found:
        raise ValueError(f'{out_dir} holds no started run to resume')
