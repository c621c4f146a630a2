"""WhipParams validation, dict round trip, WHIP.json reading and writing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mocapwhip.errors import InputError
from mocapwhip.whip import WhipParams, load_whip, read_whip_file, save_whip


def test_defaults_match_the_printed_whip() -> None:
    p = WhipParams()
    assert p.n_links == 20
    assert p.total_length == pytest.approx(1.0, rel=1e-12)
    assert p.total_mass == pytest.approx(0.2, rel=1e-12)
    # solid sphere of 50 mm diameter: 0.4 m r^2
    assert np.allclose(p.inertias, 0.4 * 0.010 * 0.025**2, rtol=1e-12)
    assert p.gravity == 9.81


def test_per_joint_arrays_and_round_trip() -> None:
    k = np.linspace(0.0, 0.1, 4)
    p = WhipParams(n_links=4, stiffness=k, damping=0.01, link_mass=[0.02, 0.015, 0.01, 0.005])
    assert p.k.tolist() == k.tolist()
    assert p.b.tolist() == [0.01] * 4
    assert WhipParams.from_dict(p.to_dict()) == p
    assert json.loads(json.dumps(p.to_dict())) == p.to_dict()
    with pytest.raises(ValueError):
        p.k[0] = 1.0  # read-only


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"link_mass": -0.01}, "link_mass must be positive"),
    ({"link_length": 0.0}, "link_length must be positive"),
    ({"stiffness": -1.0}, "stiffness must be non-negative"),
    ({"damping": float("nan")}, "damping must be finite"),
    ({"n_links": 3, "stiffness": [0.1, 0.2]}, "n_links=3"),
    ({"n_links": 0}, "n_links must be a positive integer"),
    ({"gravity": -9.81}, "gravity"),
])
def test_invalid_values(kwargs: dict, match: str) -> None:
    with pytest.raises(InputError, match=match):
        WhipParams(**kwargs)


def test_unknown_key_is_named() -> None:
    with pytest.raises(InputError, match="unknown key 'stifness'"):
        WhipParams.from_dict({"n_links": 3, "stifness": 0.1})


def test_save_load_keeps_identification(tmp_path) -> None:
    p = WhipParams(n_links=5, stiffness=0.02, damping=[0.0, 0.01, 0.01, 0.01, 0.01])
    path = tmp_path / "whip.json"
    save_whip(path, p, identification={"tip_error_mean_m": 0.03, "trials": ["a", "b"]})
    assert load_whip(path) == p
    rec = read_whip_file(path)
    assert rec.params == p
    assert rec.identification == {"tip_error_mean_m": 0.03, "trials": ["a", "b"]}
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temporary file


def test_load_whip_errors_name_the_file(tmp_path) -> None:
    path = tmp_path / "whip.json"
    path.write_text(json.dumps({"n_links": 2, "colour": "red"}))
    with pytest.raises(InputError, match=r"whip\.json: unknown key 'colour'"):
        load_whip(path)
    path.write_text(json.dumps({"n_links": 2, "link_mass": -1}))
    with pytest.raises(InputError, match="link_mass must be positive"):
        load_whip(path)
    path.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_whip(path)
    with pytest.raises(InputError, match="file not found"):
        load_whip(tmp_path / "missing.json")


def test_structure_key_ignores_stiffness_and_damping() -> None:
    a = WhipParams(n_links=3, stiffness=0.1, damping=0.01)
    assert a.structure_key() == WhipParams(n_links=3).structure_key()
    assert a.structure_key() != WhipParams(n_links=3, link_mass=0.02).structure_key()
