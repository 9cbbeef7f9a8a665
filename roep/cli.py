"""One-line errors for command-line overrides that Hydra would reject with a multi-line message (or,
in a sweep, only when it reaches the bad job): checked on sys.argv before Hydra composes anything.
"""
from __future__ import annotations

import sys
from dataclasses import fields
from pathlib import Path

from roep.config import HOLDOUT_CHOICES, ConfigError, check_seed

CONF = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("profile", "policy", "logger", "stage")


def group_options(group: str) -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in (CONF / group).glob("*.yaml")))


def _overrides(argv):
    for arg in argv:
        if arg.startswith("-") or "=" not in arg:
            continue  # -m, --multirun, --cfg job ...
        key, value = arg.split("=", 1)
        key = key.lstrip("+~")
        if "(" in value or value.startswith("["):
            continue  # sweep functions (range, choice, ...) and lists: left to Hydra and validate()
        yield key, [v.strip() for v in value.split(",")] if value else [value]


def check_overrides(argv, schema, groups=GROUPS, choices=None) -> None:
    """Raise ConfigError for an unknown top-level setting, group option or choice in `argv`."""
    known = {f.name for f in fields(schema)} | {"hydra"}
    choices = choices or {}
    for key, values in _overrides(argv):
        top = key.split(".")[0].split("@")[0]
        if top not in known:
            raise ConfigError(f"unknown setting {key!r}; valid settings: {', '.join(sorted(known - {'hydra'}))}")
        options = group_options(top) if key in groups else choices.get(key)
        for value in values:
            if options is not None and value not in options:
                raise ConfigError(f"{key}={value!r} is not valid; valid choices: {', '.join(options)}")
            if key == "seed":
                check_seed(value)


def check_argv(schema, choices=None, groups=GROUPS) -> None:
    """check_overrides on sys.argv; prints the one line and exits 2 on a bad value."""
    try:
        check_overrides(sys.argv[1:], schema, groups, choices)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)


TRAIN_CHOICES = {"holdout": HOLDOUT_CHOICES}
