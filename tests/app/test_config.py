"""One validation machinery for every config dataclass: types from the annotations, bounds
from field metadata, errors naming the file and the dotted key."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import pytest

from motskit.config import ConfigError, from_dict, load, to_dict, validate


@dataclass
class Inner:
    rate: float = field(default=0.5, metadata={"bounds": (0.0, 1.0)})
    name: Literal["a", "b"] = "a"


@dataclass
class Outer:
    on: bool = False
    count: int = field(default=3, metadata={"bounds": (1, None)})
    scale: float = 1.0
    size: tuple[int, int] = (4, 5)
    steps: tuple[int, ...] = field(default=(1, 2), metadata={"bounds": (0, 10)})
    label: str | None = None
    inner: Inner = field(default_factory=Inner)


def test_good_values_are_converted():
    o = from_dict(Outer, {"on": True, "count": 4.0, "scale": 2, "size": [6, 7], "steps": [3],
                          "label": "x", "inner": {"rate": 1, "name": "b"}}, "f.yaml")
    assert o == Outer(True, 4, 2.0, (6, 7), (3,), "x", Inner(1.0, "b"))
    assert isinstance(o.scale, float) and isinstance(o.count, int)
    assert from_dict(Outer, to_dict(o)) == o


@pytest.mark.parametrize("data, key, words", [
    ({"on": "false"}, "on", "true or false"),
    ({"on": 1}, "on", "true or false"),
    ({"count": 3.7}, "count", "whole number"),
    ({"count": "ten"}, "count", "whole number"),
    ({"count": True}, "count", "whole number"),
    ({"count": 0}, "count", "must be in [1, inf]"),
    ({"scale": float("nan")}, "scale", "finite"),
    ({"scale": float("inf")}, "scale", "finite"),
    ({"scale": [1, 2]}, "scale", "expected a number"),
    ({"size": [1]}, "size", "2 values"),
    ({"size": 3}, "size", "expected a list"),
    ({"steps": [1, 11]}, "steps", "must be in [0, 10]"),
    ({"label": 5}, "label", "string"),
    ({"inner": 5}, "inner", "mapping of Inner"),
    ({"inner": {"rate": 1.5}}, "inner.rate", "must be in [0.0, 1.0]"),
    ({"inner": {"name": "c"}}, "inner.name", "one of ['a', 'b']"),
    ({"inner": {"nope": 1}}, "inner", "unknown key(s) ['nope']"),
    ({"nope": 1}, None, "unknown key(s) ['nope']"),
])
def test_bad_values_name_file_and_key(data, key, words):
    with pytest.raises(ConfigError) as e:
        from_dict(Outer, data, "cfg.yaml")
    msg = str(e.value)
    assert msg.startswith(f"cfg.yaml: {key}: " if key else "cfg.yaml: "), msg
    assert words in msg, msg
    assert isinstance(e.value, ValueError)


def test_validate_checks_configs_built_in_code():
    with pytest.raises(ConfigError, match="opts: inner.rate: must be in"):
        validate(Outer(inner=Inner(rate=-1.0)), "opts")
    with pytest.raises(ConfigError, match="opts: on: expected true or false"):
        validate(Outer(on="yes"), "opts")


def test_load_names_the_yaml_file(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("inner:\n  rate: .nan\n")
    with pytest.raises(ConfigError, match=rf"{p}: inner.rate: expected a finite number"):
        load(Outer, p)


@pytest.mark.parametrize("yaml_text, key, words", [
    ("motion: {predict: 'false'}", "motion.predict", "true or false"),  # was taken as "on"
    ("lifecycle: {keep_alive: 3.7}", "lifecycle.keep_alive", "whole number"),
    ("car: {iou_weight: .nan}", "car.iou_weight", "finite"),
    ("car: {threshold: [1, 2]}", "car.threshold", "expected a number"),  # was a numpy error mid-run
    ("lifecycle: {keep_alive: ten}", "lifecycle.keep_alive", "whole number"),  # was a traceback
    ("car: 5", "car", "mapping"),  # was a traceback
    ("lifecycle: {keep_alive: -1}", "lifecycle.keep_alive", "must be in"),
])
def test_bad_tracker_configs_from_the_issue(tmp_path, yaml_text, key, words):
    from motskit.tracking import load_tracker_config

    p = tmp_path / "tracker.yaml"
    p.write_text(yaml_text + "\n")
    with pytest.raises(ConfigError) as e:
        load_tracker_config(p)
    assert str(e.value).startswith(f"{p}: {key}: ") and words in str(e.value), str(e.value)


def test_associate_cli_reports_a_bad_tracker_config(tmp_path, capsys, synth_root):
    from motskit.cli.main import main

    p = tmp_path / "tracker.yaml"
    p.write_text("lifecycle: {keep_alive: ten}\n")
    rc = main(["associate", "--detections", str(synth_root / "instances_txt"), "--out", str(tmp_path / "o"),
               "--tracker", str(p), "--quiet"])
    assert rc == 1
    assert f"{p}: lifecycle.keep_alive: expected a whole number" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() or not list((tmp_path / "o").iterdir())


def _config_classes():
    from motskit.data.synth import SynthConfig
    from motskit.models.pointtrack.config import EmbedderConfig, TrainConfig
    from motskit.models.solov2.config import SOLOv2Config
    from motskit.models.solov2.train import TrainSegConfig
    from motskit.pipeline import PipelineConfig
    from motskit.tracking.config import TrackerConfig

    return [PipelineConfig, TrackerConfig, SynthConfig, EmbedderConfig, TrainConfig, SOLOv2Config, TrainSegConfig]


@pytest.mark.parametrize("cls", _config_classes(), ids=lambda c: c.__name__)
def test_every_config_dataclass_goes_through_the_same_checks(cls):
    """Defaults satisfy their own annotations and bounds, round-trip, and a wrong type in
    any top-level scalar field is caught with its key."""
    d = cls()
    validate(d, cls.__name__)
    assert from_dict(cls, to_dict(d), cls.__name__) == d
    hints = __import__("typing").get_type_hints(cls)

    for f in dataclasses.fields(cls):
        if hints.get(f.name) in (int, float, bool):
            with pytest.raises(ConfigError, match=rf"^{cls.__name__}: {f.name}: "):
                from_dict(cls, {f.name: "not a value"}, cls.__name__)

