"""Marker roles: default recognition and TOML overrides."""

from __future__ import annotations

from pathlib import Path

import pytest

from mocapwhip.errors import InputError
from mocapwhip.ingest.roles import (assign_roles, default_roles, load_roles,
                                    optional_role_candidates)


@pytest.mark.parametrize("names", [
    [f"whip{k}" for k in range(1, 21)],
    [f"W{k:02d}" for k in range(1, 21)],
    [f"link_{k}" for k in range(1, 21)],
    [f"L{k}" for k in range(1, 21)],
])
def test_link_namings(names: list[str]) -> None:
    shuffled = names[::-1]
    roles, notes = default_roles(["RShoulder", "right_elbow", "Wrist", "Handle", "Target",
                                  "head"] + shuffled)
    assert roles["shoulder"] == "RShoulder" and roles["elbow"] == "right_elbow"
    assert roles["wrist"] == "Wrist" and roles["handle"] == "Handle"
    assert roles["target"] == "Target"
    assert [roles[f"link_{k}"] for k in range(1, 21)] == names  # ordered by number
    assert "head" not in roles.values() and notes == []


def test_tip_is_last_link_and_ambiguity_noted() -> None:
    roles, notes = default_roles(["W1", "W2", "Tip", "Shoulder_L", "Shoulder_R"])
    assert roles["link_3"] == "Tip"
    assert "shoulder" not in roles and notes == []  # optional: no warning
    assert optional_role_candidates(["W1", "Shoulder_L", "Shoulder_R", "LELB"]) == {
        "shoulder": ["Shoulder_L", "Shoulder_R"]}
    roles, notes = default_roles(["Handle", "grip", "W1"])
    assert "handle" not in roles and any("role handle is ambiguous (Handle, grip)" in n
                                         for n in notes)


def test_toml_override(tmp_path: Path) -> None:
    p = tmp_path / "roles.toml"
    p.write_text('[roles]\nhandle = "New 0000"\nshoulder = "New 0003"\n'
                 'links = ["New 0004", "New 0005"]\ntip = "New 0006"\n')
    markers = ["New 0000", "New 0003", "New 0004", "New 0005", "New 0006", "W01", "other"]
    roles, _ = assign_roles(markers, load_roles(p))
    assert roles["handle"] == "New 0000" and roles["shoulder"] == "New 0003"
    assert [roles[f"link_{k}"] for k in (1, 2, 3)] == ["New 0004", "New 0005", "New 0006"]
    assert "link_4" not in roles  # the listed links replace the recognised W01


def test_bad_roles_files(tmp_path: Path) -> None:
    p = tmp_path / "r.toml"
    p.write_text('[roles]\nhandle = "Nope"\n')
    with pytest.raises(InputError, match="handle = 'Nope', which is not a marker"):
        assign_roles(["a", "b"], load_roles(p))
    p.write_text('[roles]\nelbo = "a"\n')
    with pytest.raises(InputError, match="unknown role 'elbo'"):
        load_roles(p)
    p.write_text('[roles\nhandle = "a"\n')
    with pytest.raises(InputError, match="not valid TOML") as ei:
        load_roles(p)
    assert ei.value.line == 1
    with pytest.raises(InputError, match="not found"):
        load_roles(tmp_path / "missing.toml")
    p.write_text('[roles]\nhandle = "a"\nwrist = "a"\n')
    with pytest.raises(InputError, match="two roles"):
        assign_roles(["a", "b"], load_roles(p))
    # a folder or a binary file is refused by name (were IsADirectoryError / UnicodeDecodeError)
    with pytest.raises(InputError, match="is a folder, not a file") as ei:
        load_roles(tmp_path)
    assert ei.value.path == str(tmp_path)
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(16))
    with pytest.raises(InputError, match="not a roles TOML file: binary") as ei:
        load_roles(p)
    assert ei.value.path == str(p)
