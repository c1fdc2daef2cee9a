"""The formation file: its loader's refusals (file, key and value named), the separation check
at load against analytic distances, and the presets (no sockets)."""
from __future__ import annotations

import math

import pytest

from gvac.common.config import ConfigError
from gvac.common.formation import Follower, check_separation, load_formation, pair_min_distance


def _write(tmp_path, text, name="f.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = ("leader: {scenario: figure8}\nmin_separation_m: 1.0\nleader_timeout_s: 0.4\n"
        "followers:\n  - {offset_m: [-1.5, 1.5, 0.0], frame: leader}\n  - {offset_m: [0.0, 3.5, -0.5], frame: world}\n")


def test_a_good_file_loads_with_its_values(tmp_path):
    f = load_formation(_write(tmp_path, GOOD))
    assert f.leader_scenario == "figure8" and f.min_separation_m == 1.0 and f.leader_timeout_s == 0.4
    assert f.followers == (Follower((-1.5, 1.5, 0.0), "leader"), Follower((0.0, 3.5, -0.5), "world"))
    assert f.vehicles == 3
    assert load_formation(_write(tmp_path, GOOD), vehicles=3).vehicles == 3


def test_a_contradicting_vehicle_count_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"--vehicles 4 contradicts .*f\.yaml.*2 followers are 3 vehicles"):
        load_formation(_write(tmp_path, GOOD), vehicles=4)


@pytest.mark.parametrize("text, match", [
    ("leader: {scenario: figure8}\nfollowers: []\n", r"f\.yaml: followers: expected a list"),
    ("leader: figure8\nfollowers: [{offset_m: [0, 2, 0]}]\n", r"f\.yaml: leader: expected \{scenario"),
    ("leader: {scenario: figure8}\nfollowers: [{offset_m: [0, 2]}]\n", r"followers\[0\]\.offset_m: expected \[north"),
    ("leader: {scenario: figure8}\nfollowers: [{offset_m: [0, .nan, 0]}]\n", r"followers\[0\]\.offset_m\[1\]: expected a finite"),
    ("leader: {scenario: figure8}\nfollowers: [{offset_m: [0, 2, 0], frame: body}]\n",
     r"followers\[0\]\.frame: must be one of leader, world, got 'body'"),
    ("leader: {scenario: figure8}\nmin_separation_m: -1\nfollowers: [{offset_m: [0, 2, 0]}]\n",
     r"min_separation_m: must be > 0, got -1"),
    ("leader: {scenario: figure8}\nleader_timeout_s: 0\nfollowers: [{offset_m: [0, 2, 0]}]\n",
     r"leader_timeout_s: must be > 0, got 0"),
    ("leader: {scenario: figure8}\nspeed: 3\nfollowers: [{offset_m: [0, 2, 0]}]\n", r"unknown key\(s\) speed"),
    ("leader: {scenario: figure8}\nfollowers: [{offset_m: [0, 2, 0], yaw: 1}]\n", r"followers\[0\]: unknown key\(s\) yaw"),
])
def test_bad_files_are_refused_naming_file_key_and_value(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_formation(_write(tmp_path, text))


def test_no_such_file(tmp_path):
    with pytest.raises(ConfigError, match="no such formation file"):
        load_formation(tmp_path / "none.yaml")


def test_pair_distances_are_the_analytic_minimum_over_the_leaders_yaw():
    a, b = Follower((3.0, 4.0, 0.0), "leader"), Follower((0.0, 1.0, 2.0), "world")
    # |a_h| = 5, |b_h| = 1, Δz = 2: sqrt(16 + 4)
    assert pair_min_distance(a, b) == pytest.approx(math.sqrt(20.0), rel=1e-15)
    # brute force over the yaw: the leader-frame offset turned, the world one fixed
    brute = min(math.dist((3 * math.cos(y) - 4 * math.sin(y), 3 * math.sin(y) + 4 * math.cos(y), 0.0), b.offset_m)
                for y in (2 * math.pi * k / 200000 for k in range(200000)))
    assert brute == pytest.approx(math.sqrt(20.0), abs=1e-6)
    assert pair_min_distance(a, Follower((0.0, 1.0, 2.0), "leader")) == pytest.approx(math.sqrt(9 + 9 + 4))
    assert pair_min_distance(b, Follower((0.0, 1.0, 2.0), "world")) == 0.0


def test_separation_refused_with_the_pair_named(tmp_path):
    # follower 1 (leader frame) 2 m out, follower 2 (world) 2.5 m out at the same height: 0.5 m at some yaw
    text = ("leader: {scenario: figure8}\nmin_separation_m: 1.0\nfollowers:\n"
            "  - {offset_m: [0.0, 2.0, 0.0], frame: leader}\n  - {offset_m: [-2.5, 0.0, 0.0], frame: world}\n")
    with pytest.raises(ConfigError, match=r"follower 1 \(leader frame\) and follower 2 \(world frame\) come 0\.500 m"):
        load_formation(_write(tmp_path, text))
    with pytest.raises(ConfigError, match=r"the leader and follower 1 \(leader frame\) come 0\.900 m"):
        check_separation([Follower((0.0, 0.0, -0.9), "leader")], 1.0, "x")
    check_separation([Follower((0.0, 0.0, -1.0), "leader")], 1.0, "x")        # exactly the minimum: taken


def test_the_presets():
    f3, f10 = load_formation("formation-3"), load_formation("formation-10")
    assert (f3.vehicles, f10.vehicles) == (3, 10)
    assert f3.leader_scenario == f10.leader_scenario == "figure8"
    for f in (f3, f10):
        every = [Follower((0.0, 0.0, 0.0), "leader"), *f.followers]
        closest = min(pair_min_distance(a, b) for i, a in enumerate(every) for b in every[i + 1:])
        assert closest == pytest.approx(1.5) and closest >= f.min_separation_m
