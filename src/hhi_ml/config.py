"""The one place that knows where configs live and how paths and the tracking URI resolve.

Job configs use two resolvers registered here: ``${abspath:p}`` (an absolute path, so the
SQLite URI and artefact locations do not depend on where a job is started) and
``${sqlite_uri:p}``. Nothing else in the package reads the working directory.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable

from omegaconf import DictConfig, OmegaConf

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def _register() -> None:
    if not OmegaConf.has_resolver("abspath"):
        OmegaConf.register_new_resolver("abspath", lambda p: os.path.abspath(os.path.expanduser(str(p))))
    if not OmegaConf.has_resolver("sqlite_uri"):
        OmegaConf.register_new_resolver("sqlite_uri", lambda p: "sqlite:///" + os.path.abspath(str(p)))


_register()


def compose(config_name: str, overrides: Iterable[str] = ()) -> DictConfig:
    """Compose a job config outside the CLI (tests, sweeps, the study runner)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():  # inside `hhi-ml <verb>`: same config dir, reuse it
        return hydra_compose(config_name=config_name, overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides))


def to_primitive(cfg: DictConfig) -> dict[str, Any]:
    """A resolved, plain-dict copy: what goes into checkpoints, run params and manifests."""
    return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False)  # type: ignore[return-value]
