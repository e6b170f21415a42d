"""The envelope's limits, the sensor's range, start attempts and rate tolerance have one place: the YAML.

The envelope has no defaults in code at all (a key left out is an error); the sources, also built
outside serve, take their keyword defaults from conf/source/<kind>.yaml, and serve fills a key a
source config leaves out from the same file. A changed YAML is checked to reach every one of them.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.util
import inspect
import shutil
from pathlib import Path

import pytest
import yaml

from hhi_ml import config
from hhi_ml.config import CONF_DIR
from hhi_ml.errors import HhiError
from hhi_ml.live import rdt
from hhi_ml.live.envelope import AxisLimits, EnvelopeConfig
from hhi_ml.live.factory import make_source
from hhi_ml.live.net import Clock
from hhi_ml.live.netft import NetFTSource
from hhi_ml.live.sources import LslSource, UdpJsonSource


def _yaml(relative: str) -> dict:
    return yaml.safe_load((CONF_DIR / relative).read_text())


def test_the_envelope_has_no_defaults_of_its_own():
    for cls in (EnvelopeConfig, AxisLimits):
        defaulted = [f.name for f in dataclasses.fields(cls)
                     if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING]
        assert defaulted == [], f"{cls.__name__}: {defaulted} have a default beside conf/envelope/walking.yaml"


def test_the_envelope_is_its_yaml():
    env = _yaml("envelope/walking.yaml")
    cfg = EnvelopeConfig.from_dict(env)
    assert cfg.linear == AxisLimits(**{k: float(v) for k, v in env["linear"].items()})
    assert cfg.angular == AxisLimits(**{k: float(v) for k, v in env["angular"].items()})
    assert (cfg.limited_fraction, cfg.timeout_s, cfg.healthy_s, cfg.clear_s, cfg.stop_after_s) == (
        env["limited_fraction"], env["watchdog"]["timeout_ms"] / 1000, env["watchdog"]["healthy_ms"] / 1000,
        env["guard"]["clear_ms"] / 1000, env["guard"]["stop_after_s"])


@pytest.mark.parametrize("path", [("limited_fraction",), ("watchdog", "timeout_ms"), ("watchdog", "healthy_ms"),
                                  ("guard", "clear_ms"), ("guard", "stop_after_s"), ("linear", "max_jerk")])
def test_an_envelope_key_left_out_is_an_error_not_a_default(path):
    env = copy.deepcopy(_yaml("envelope/walking.yaml"))
    node = env
    for name in path[:-1]:
        node = node[name]
    del node[path[-1]]
    with pytest.raises(HhiError, match=path[-1]):
        EnvelopeConfig.from_dict(env)


def _defaults(function) -> dict:
    return {name: p.default for name, p in inspect.signature(function).parameters.items()
            if p.default is not inspect.Parameter.empty}


# (callable, its YAML, {parameter: (YAML key, factor)}): what the YAML says, in the callable's units.
SOURCE_DEFAULTS = [
    (NetFTSource.__init__, "source/netft.yaml", {"start_attempts": ("start_attempts", 1), "retry_s": ("retry_ms", 1e-3),
                                                 "bias_on_start": ("bias_on_start", 1),
                                                 "rate_tolerance": ("rate_tolerance", 1)}),
    (UdpJsonSource.__init__, "source/udp.yaml", {"rate_tolerance": ("rate_tolerance", 1)}),
    (LslSource.__init__, "source/lsl.yaml", {"rate_tolerance": ("rate_tolerance", 1)}),
    (LslSource.find, "source/lsl.yaml", {"rate_tolerance": ("rate_tolerance", 1)}),
]


@pytest.mark.parametrize("function, relative, keys", SOURCE_DEFAULTS, ids=lambda x: getattr(x, "__qualname__", None))
def test_a_source_default_is_its_yaml(function, relative, keys):
    defaults, values = _defaults(function), _yaml(relative)
    for parameter, (key, factor) in keys.items():
        assert defaults[parameter] == values[key] * factor, f"{function.__qualname__}({parameter}) vs {relative}: {key}"


def test_the_calibrations_units_are_the_netft_yamls():
    """A calibration without units (an RDT reply that names none) is read as the config's units."""
    netft, defaults = _yaml("source/netft.yaml"), _defaults(rdt.Calibration)
    assert (defaults["force_units"], defaults["torque_units"]) == (netft["force_units"], netft["torque_units"])


@pytest.fixture()
def changed_conf(tmp_path, monkeypatch):
    """The config tree in use is a copy with a netft start_attempts of 7 and a udp rate_tolerance of
    1.5 (one the arrival check refuses)."""
    conf = tmp_path / "conf"
    shutil.copytree(CONF_DIR, conf)
    for relative, key, value in (("source/netft.yaml", "start_attempts", 7), ("source/udp.yaml", "rate_tolerance", 1.5)):
        text = (conf / relative).read_text()
        assert yaml.safe_load(text)[key] != value
        (conf / relative).write_text(text.replace(f"\n{key}: ", f"\n{key}: {value}  # was ", 1))
        assert yaml.safe_load((conf / relative).read_text())[key] == value
    cached = getattr(config, "_conf_file", None)  # conf_values' cache of the files read
    monkeypatch.setattr(config, "CONF_DIR", conf)
    cached and cached.cache_clear()
    yield conf
    cached and cached.cache_clear()  # the real tree again once monkeypatch has put CONF_DIR back


def _fresh(module: str):
    """The module's code run again as a new module (the one in sys.modules untouched): its
    import-time defaults read the config tree in use now."""
    path = Path(importlib.import_module(module).__file__)
    spec = importlib.util.spec_from_file_location(f"_fresh_{path.stem}", path)
    fresh = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fresh)
    return fresh


def test_a_changed_yaml_reaches_the_source_defaults(changed_conf):
    assert _defaults(_fresh("hhi_ml.live.netft").NetFTSource.__init__)["start_attempts"] == 7
    assert _defaults(_fresh("hhi_ml.live.sources").UdpJsonSource.__init__)["rate_tolerance"] == 1.5


def test_serve_fills_a_left_out_source_key_from_its_yaml(changed_conf):
    """A udp source config without rate_tolerance gets the YAML's, here one that is refused."""
    with pytest.raises(HhiError, match="source.rate_tolerance=1.5"):
        make_source({"kind": "udp", "address": "127.0.0.1:0", "rate_hz": 100}, Clock(), None, None).close()
