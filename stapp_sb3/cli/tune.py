"""``stapp tune``: run or resume an Optuna study of an algorithm's hyperparameters, or report on one."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from stapp_sb3.training.config import ALGORITHMS
from stapp_sb3.tuning.storage import STORAGE_ENV
from stapp_sb3.tuning.study_config import OBJECTIVES, StudyConfig

COMMAND = "tune"
HELP = "tune hyperparameters with Optuna (journal file or RDB storage, several workers), or --report on a study"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--study-name", required=True, help="name of the study (its journal file, its trial folders)")
    storage = parser.add_mutually_exclusive_group()
    storage.add_argument(
        "--storage",
        metavar="URL",
        help=f"postgresql://..., mysql://..., sqlite:///FILE or FILE.journal (default: ${STORAGE_ENV}, else "
        "<log-dir>/optuna/<study-name>.journal); a password here shows in ps: use --storage-file or "
        f"${STORAGE_ENV} for one (it is printed as ***)",
    )
    storage.add_argument("--storage-file", metavar="PATH", help="a file (chmod 600) whose one line is the storage URL")
    parser.add_argument("--log-dir", default="logs", help="folder of the journal and of trial run folders")
    parser.add_argument("--report", action="store_true", help="print the trials table and write the report files")
    parser.add_argument("--out", metavar="DIR", help="report folder (default: <log-dir>/optuna/<study-name>/report)")
    parser.add_argument(
        "--study-config",
        metavar="FILE",
        help="YAML of the study's fixed parts (tuning/*.yaml; "
        "default: tuning/default.yaml, built in); the flags below override it",
    )
    parser.add_argument(
        "--n-trials",
        type=int,
        default=20,
        help="run until the study has this many COMPLETE, PRUNED or RUNNING trials (default: 20)",
    )
    parser.add_argument("--workers", type=int, default=1, help="worker processes on this machine (default: 1)")
    parser.add_argument("--algo", choices=ALGORITHMS, default=argparse.SUPPRESS, help="algorithm to tune")
    parser.add_argument("--budget", type=int, default=argparse.SUPPRESS, help="training timesteps per trial")
    parser.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default=argparse.SUPPRESS,
        help="tcr: maximize TCR with pruning; multi: TCR and -(CPBAA + CPBAT), NSGA-II, no pruning",
    )


def study_config_from_args(args: argparse.Namespace) -> StudyConfig:
    from stapp_sb3.tuning.study_config import load_study_config, study_config_from_dict

    overrides = {name: getattr(args, name) for name in ("algo", "budget", "objective") if hasattr(args, name)}
    if args.study_config:
        return load_study_config(args.study_config, overrides)
    return study_config_from_dict(overrides, "flags")


def storage_flags(args: argparse.Namespace) -> str:
    from stapp_sb3.tuning.storage import redacted

    """The storage flags that name this run's storage again, its password masked (none for ``$STAPP_STORAGE``)."""
    if args.storage is not None:
        return f" --storage {shlex.quote(redacted(args.storage))}"
    if args.storage_file is not None:
        return f" --storage-file {shlex.quote(args.storage_file)}"
    return ""


def report(args: argparse.Namespace, url: str | None) -> int:
    from stapp_sb3.tuning.report import load_existing_study, study_summary, trials_table, write_report
    from stapp_sb3.tuning.storage import journal_path, open_storage

    if url is None and not journal_path(args.study_name, args.log_dir).exists():
        raise ValueError(f"no journal {journal_path(args.study_name, args.log_dir)} (pass --storage or --log-dir)")
    defaults = StudyConfig()
    storage = open_storage(
        url,
        args.study_name,
        args.log_dir,
        defaults.heartbeat_interval,
        defaults.grace_period,
        defaults.max_retry,
    )
    study = load_existing_study(storage, args.study_name)
    print(trials_table(study))
    print(study_summary(study))
    out_dir = Path(args.out) if args.out else Path(args.log_dir) / "optuna" / args.study_name / "report"
    for path in write_report(study, out_dir):
        print(f"wrote {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    from stapp_sb3.tuning.report import study_summary
    from stapp_sb3.tuning.storage import passwords, storage_url
    from stapp_sb3.tuning.study import run_study

    url = storage_url(args.storage, args.storage_file)
    if args.storage is not None and passwords(args.storage):
        print(
            f"stapp tune: warning: --storage holds a password, which every user of this machine sees in ps; put the "
            f"URL in ${STORAGE_ENV} or in a file given to --storage-file instead",
            file=sys.stderr,
        )
    if args.report:
        return report(args, url)
    study_config = study_config_from_args(args)
    if study_config.objective == "multi":
        print("multi-objective study: no pruning (Optuna's trial.report supports single-objective studies only)")
    study = run_study(args.study_name, study_config, args.n_trials, args.workers, url, args.log_dir)
    print(study_summary(study))
    print(f"report: stapp tune --report --study-name {shlex.quote(args.study_name)}{storage_flags(args)}")
    return 0
