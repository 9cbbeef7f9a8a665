"""One-line errors for command lines, checked on sys.argv before Hydra starts a job.

Two checks, both before anything is trained or rendered:
1. `check_overrides`: unknown settings, group options and choices, with the valid ones named (cheap,
   before Hydra is imported into the picture).
2. `check_composition`: the config composed as Hydra will compose it (for -m, every value of every
   sweep), then our validation. Hydra's multi-line composition and type errors become one line.
A bad value prints `error: ...` and exits 2, never a traceback, also for the last job of a sweep.
"""
from __future__ import annotations

import sys
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Callable

from roep.config import HOLDOUT_CHOICES, check_seed
from roep.errors import ConfigError, UsageError, first_line

CONF = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("profile", "perception", "learner", "acting", "policy", "logger", "stage")
MULTIRUN = ("-m", "--multirun")
# these choose another config or only print: composing ours would check the wrong thing
OTHER_CONFIG = ("-cn", "--config-name", "-cp", "--config-path", "-cd", "--config-dir", "--help", "-h", "--hydra-help",
                "--info", "-i", "--shell-completion", "-sc")


def group_options(group: str) -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in (CONF / group).glob("*.yaml")))


def _overrides(argv):
    for arg in argv:
        if arg.startswith("-") or "=" not in arg:
            continue  # -m, --multirun, --cfg job ...
        key, value = arg.split("=", 1)
        key = key.lstrip("+~")
        if "(" in value or value.startswith("[") or value.startswith("{"):
            continue  # sweep functions (range, choice, ...), lists and dicts: left to the composition check
        yield key, [v.strip() for v in value.split(",")] if value else [value]


def check_overrides(argv, schema, groups=GROUPS, choices=None) -> None:
    """Raise ConfigError for an unknown top-level setting, group option or choice in `argv`."""
    known = {f.name for f in fields(schema)} | {"hydra"}
    choices = choices or {}
    overrides = list(_overrides(argv))
    one_stage = next((values for key, values in overrides if key == "stage"), None)
    ignored = next((key for key, _ in overrides if key.startswith("stages.")), None)
    if one_stage and ignored:  # +stage=Lx trains `stage` alone; the curriculum's `stages` would be silently unused
        setting = ignored.split(".", 2)[-1]
        raise ConfigError(f"{ignored} has no effect with +stage={one_stage[0]}, which trains that stage alone; "
                          f"set it as stage.{setting}")
    for key, values in overrides:
        top = key.split(".")[0].split("@")[0].split("/")[0]
        if top not in known:
            raise ConfigError(f"unknown setting {key!r}; valid settings: {', '.join(sorted(known - {'hydra'}))}")
        options = group_options(top) if key in groups else choices.get(key)
        for value in values:
            if options is not None and value not in options:
                raise ConfigError(f"{key}={value!r} is not valid; valid choices: {', '.join(options)}")
            if key == "seed":
                check_seed(value)


def moved(key: str) -> str:
    """Where a method setting that profiles once held lives now: its group (conf/perception, learner, acting)."""
    from roep.config import ActingConfig, LearnerConfig, PerceptionConfig

    parent, _, name = key.partition(".")
    name = name.split(".")[0]
    if parent != "profile":
        return ""
    name = {"learner": "name", "perception_weights": "backbone"}.get(name, name)
    for group, schema in (("perception", PerceptionConfig), ("learner", LearnerConfig), ("acting", ActingConfig)):
        if name in schema.__dataclass_fields__:
            return f" ({name} is a setting of the {group} group now: {group}.{name})"
    return " (it is profile.backbone now)" if name == "backbone" else ""


def composition_error(exc: Exception, base=None) -> ConfigError:
    """Hydra's and OmegaConf's many-line composition errors as one line naming the value; `base`, the
    config without overrides, names the valid keys where a key is unknown."""
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

    chain, cause = [exc], exc.__cause__
    while cause is not None and len(chain) < 5:
        chain.append(cause)
        cause = cause.__cause__
    omega = next((e for e in chain if isinstance(e, OmegaConfBaseException)), None)
    override = next((first_line(e).split("override ", 1)[1] for e in chain
                     if first_line(e).startswith("Error merging override ")), None)
    if isinstance(omega, (ConfigKeyError, ConfigAttributeError)) and omega.full_key:
        parent = omega.full_key.rpartition(".")[0]
        node = OmegaConf.select(base, parent) if base is not None and parent else None
        if isinstance(node, DictConfig):
            valid = ", ".join(map(str, node))
            return ConfigError(f"unknown setting {omega.full_key!r}; valid keys of {parent}: {valid}{moved(omega.full_key)}")
        if is_dataclass(getattr(omega, "object_type", None)):
            valid = ", ".join(f.name for f in fields(omega.object_type))
            return ConfigError(f"unknown setting {omega.full_key!r}; valid keys there: {valid}")
    if omega is not None and override is not None:
        return ConfigError(f"{override} is not valid: {first_line(omega)}")
    if omega is not None and getattr(omega, "full_key", None):
        return ConfigError(f"{omega.full_key}: {first_line(omega)}")
    message = "; ".join(dict.fromkeys(first_line(e) for e in chain))
    if message.startswith("Ambiguous value for argument"):
        message += ": add -m to sweep over its values, or write a list as key=[a,b]"
    return ConfigError(message)


def jobs(overrides: list[str], multirun: bool) -> list[list[str]]:
    """The override lists to compose: one, or under -m one per value of each sweep (the others at their
    first value), which finds every bad value without composing the whole product."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides)
    options = []
    for o in parsed:
        if multirun and o.is_sweep_override():
            key = o.get_key_element()
            options.append([f"{key}={value}" for value in o.sweep_string_iterator()])
        else:
            options.append([o.input_line])
    base = [values[0] for values in options]
    variants = [base]
    for i, values in enumerate(options):
        variants += [base[:i] + [value] + base[i + 1:] for value in values[1:]]
    return variants


def check_composition(config_name: str, argv, validator: Callable) -> None:
    """Compose `config_name` with the command line's overrides as Hydra will, and validate each job."""
    if any(arg in OTHER_CONFIG or arg.split("=")[0] in OTHER_CONFIG for arg in argv):
        return
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    multirun = any(arg in MULTIRUN for arg in argv)
    overrides = [arg for arg in argv if not arg.startswith("-")]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        try:
            for variant in jobs(overrides, multirun):
                cfg = compose(config_name, overrides=variant, return_hydra_config=True)
                validator(cfg)
                where = ("hydra.sweep.dir", "hydra.sweep.subdir") if multirun else ("hydra.run.dir",)
                for key in where:
                    value = OmegaConf.select(cfg, key)
                    if value is not None and not str(value).strip():
                        raise ConfigError(f"{key}={value!r} is not valid; give a directory")
        except UsageError:
            raise
        except (HydraException, OmegaConfBaseException, ValueError) as exc:
            raise composition_error(exc, compose(config_name, overrides=[])) from None


def check_argv(schema, config_name: str, validator: Callable, choices=None, groups=GROUPS) -> None:
    """Both checks on sys.argv; prints the one line and exits 2 on a bad value."""
    try:
        check_overrides(sys.argv[1:], schema, groups, choices)
        check_composition(config_name, sys.argv[1:], validator)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)


TRAIN_CHOICES = {"holdout": HOLDOUT_CHOICES}
