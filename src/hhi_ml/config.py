"""The one place that knows where configs live and how paths and the tracking URI resolve.

Job configs use two resolvers registered here: ``${abspath:p}`` (an absolute path, so the
SQLite URI and artefact locations do not depend on where a job is started) and
``${sqlite_uri:p}``. Nothing else in the package reads the working directory.
"""

from __future__ import annotations

import copy
import functools
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

from omegaconf import DictConfig, ListConfig, OmegaConf

from hhi_ml.errors import HhiError

_PACKAGE = Path(__file__).resolve().parent
# The one config tree is the checkout's top-level conf/ (what a lab edits); a wheel ships it inside
# the package as hhi_ml/conf (setup.py maps it), so a plain `pip install .` runs every verb. An
# editable install or PYTHONPATH=src has no hhi_ml/conf: the tree is two levels up, beside src/.
CONF_DIR = _PACKAGE / "conf" if (_PACKAGE / "conf").is_dir() else _PACKAGE.parents[1] / "conf"


def _register() -> None:
    if not OmegaConf.has_resolver("abspath"):
        OmegaConf.register_new_resolver("abspath", lambda p: os.path.abspath(os.path.expanduser(str(p))))
    if not OmegaConf.has_resolver("sqlite_uri"):
        OmegaConf.register_new_resolver("sqlite_uri", lambda p: "sqlite:///" + os.path.abspath(str(p)))
    if not OmegaConf.has_resolver("conf_dir"):  # study.yaml's searchpath: the tree in use, checkout or wheel
        OmegaConf.register_new_resolver("conf_dir", lambda: str(CONF_DIR))


_register()


def compose(config_name: str, overrides: Iterable[str] = ()) -> DictConfig:
    """Compose a job config outside the CLI (tests, sweeps, the study runner)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    import warnings

    # conf/train.yaml searches the workspace's experiments/conf (sweep winners); none yet is normal
    warnings.filterwarnings("ignore", message=r"provider=hydra.searchpath.*experiments/conf is not available")
    if GlobalHydra.instance().is_initialized():  # inside `hhi-ml <verb>`: same config dir, reuse it
        return hydra_compose(config_name=config_name, overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides))


def conf_values(relative: str) -> dict[str, Any]:
    """One file of the config tree (``source/netft.yaml``), unresolved, as plain values (a copy).

    A class that is also built outside Hydra (tests, benchmarks, an emulator) takes its defaults
    from here, so the YAML stays the one place of each value (tests/test_defaults_from_yaml.py)."""
    return copy.deepcopy(_conf_file(relative))


@functools.lru_cache(maxsize=None)
def _conf_file(relative: str) -> dict[str, Any]:
    path = CONF_DIR / relative
    try:
        return OmegaConf.to_container(OmegaConf.load(path), resolve=False)  # type: ignore[return-value]
    except OSError as exc:
        raise HhiError(f"{path}: cannot read the shipped config ({exc.strerror or exc})") from None


@functools.lru_cache(maxsize=8)
def _base(config_name: str, overrides: tuple[str, ...]) -> DictConfig:
    return compose(config_name, overrides)


def _is_group(override) -> bool:
    """Does an override select a config group (``model=gru``, ``hydra/launcher=joblib``) rather than set a value?"""
    key = override.key_or_group
    return (override.package is not None or "/" in key or key.split(".")[0] in ("experiment", "hydra")
            or (CONF_DIR / key.replace(".", "/")).is_dir())


def compose_job(common: Sequence[str], job: Sequence[str], config_name: str = "train") -> DictConfig:
    """``compose(config_name, [*common, *job])``, composing the common part once per process.

    A grid's jobs differ from each other only in values (``data.delay_ms=50``, ``seed=1``);
    Hydra applies such overrides after the defaults list, one by one, which is exactly what
    is done here on a copy of the common config — the same config at a fraction of a full
    composition's cost (hundreds of jobs are keyed and trained per study). A job that
    selects a config group (``model=gru``) is composed in full. (Hydra's own override step,
    ``ConfigLoaderImpl._apply_overrides_to_config``, is internal API: hydra-core is pinned, and
    tests/orchestration/test_keys.py checks both paths give the same config.)
    """
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(list(job))
    except Exception as exc:  # the override grammar's error names the bad override
        raise HhiError(f"job overrides {' '.join(job)}: {exc}") from None
    if any(_is_group(o) for o in parsed):
        return compose(config_name, [*common, *job])
    cfg = copy.deepcopy(_base(config_name, tuple(common)))
    ConfigLoaderImpl._apply_overrides_to_config(parsed, cfg)
    return cfg


def to_primitive(cfg: DictConfig) -> dict[str, Any]:
    """A resolved, plain-dict copy: what goes into checkpoints, run params and manifests."""
    return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)  # type: ignore[return-value]


# Sections a job composed from conf/train.yaml inherits from a study's or sweep's config.
SHARED = ("paths", "dataset", "data", "model", "trainer", "tracking")


def override_value(value: Any) -> str:
    """A value as Hydra's override grammar reads it back (strings quoted: paths, URLs, ``${…}``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple, ListConfig)):
        return "[" + ",".join(override_value(v) for v in value) + "]"
    if isinstance(value, (dict, DictConfig)):
        return "{" + ",".join(f"{k}:{override_value(v)}" for k, v in value.items()) + "}"
    return "'" + str(value).replace("\\", "\\\\").replace("'", "\\'") + "'"


def override(key: str, value: Any) -> str:
    """``key=value`` with the value quoted for Hydra (a path with a space or comma stays one value)."""
    return f"{key}={override_value(value)}"


def _diff(ours: Any, theirs: Any, prefix: str) -> list[str]:
    if isinstance(ours, dict) and isinstance(theirs, dict):
        out = []
        for key, value in ours.items():
            name = f"{prefix}.{key}"
            if key not in theirs:
                out.append(f"+{name}={override_value(value)}")
            else:
                out.extend(_diff(value, theirs[key], name))
        return out
    return [] if ours == theirs and type(ours) is type(theirs) else [f"{prefix}={override_value(ours)}"]


def model_choice(cfg: DictConfig) -> str:
    name = str(cfg.model.name)
    if not (CONF_DIR / "model" / f"{name}.yaml").is_file():
        raise HhiError(f"model.name={name!r} is not a file of conf/model/: jobs need a model config they can "
                       f"select by name")
    return name


def train_overrides(cfg: DictConfig) -> list[str]:
    """conf/train.yaml overrides that give a job this config's model, data, tracking, … and seed.

    Sections are compared unresolved with a plain ``train`` of the same model, so a user's
    overrides on the sweep (``model.max_epochs=50``, ``dataset.dir=…``) reach every job and
    interpolations (``data.history_ms: ${model.history_ms}``) stay live for the values a job sets.
    """
    head = [f"model={model_choice(cfg)}", f"seed={override_value(cfg.seed)}"]
    try:
        train = compose("train", head)
    except Exception as exc:  # Hydra's composition errors are about the user's overrides
        raise HhiError(f"cannot compose train with {' '.join(head)}: {exc}") from None
    diff = []
    for section in SHARED:
        ours = OmegaConf.to_container(cfg[section], resolve=False)
        diff.extend(_diff(ours, OmegaConf.to_container(train[section], resolve=False), section))
    return head + diff
