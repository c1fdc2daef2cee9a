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
    check_separation([Follower((0.0, 1.0, 0.0), "leader")], 1.0, "x")         # exactly the minimum: taken
    # one above the other: 5 m apart, but 0 m horizontally (leader frame: at every yaw), or 0.6 m
    # across frames at the yaw that lines them up (|3.0| − |2.4|), whatever the height between them
    with pytest.raises(ConfigError, match=r"the leader and follower 1 \(leader frame\) come 0\.000 m apart "
                                          r"horizontally .* one above the other is refused"):
        check_separation([Follower((0.0, 0.0, -5.0), "leader")], 1.0, "x")
    with pytest.raises(ConfigError, match=r"follower 1 \(leader frame\) and follower 2 \(world frame\) come "
                                          r"0\.600 m apart horizontally"):
        check_separation([Follower((0.0, 3.0, 0.0), "leader"), Follower((2.4, 0.0, -3.0), "world")], 1.0, "x")


def test_a_follower_placed_near_the_ground_is_refused():
    """Under a leader whose path goes down to 2 m, 1.2 m down leaves 0.8 m (< 1 m): refused with the
    follower named; 1.0 m down leaves exactly 1 m: taken."""
    from gvac.common.formation import check_floor
    with pytest.raises(ConfigError, match=r"f: followers\[1\]\.offset_m\[2\]: 1\.2 m down .* puts follower 2 at 0\.80 m"):
        check_floor([Follower((0.0, 2.0, 0.0), "leader"), Follower((0.0, 4.0, 1.2), "world")], 2.0, "f")
    check_floor([Follower((0.0, 2.0, 1.0), "leader")], 2.0, "f")


def test_the_presets():
    f3, f10 = load_formation("formation-3"), load_formation("formation-10")
    assert (f3.vehicles, f10.vehicles) == (3, 10)
    assert f3.leader_scenario == f10.leader_scenario == "figure8"
    for f in (f3, f10):
        every = [Follower((0.0, 0.0, 0.0), "leader"), *f.followers]
        closest = min(pair_min_distance(a, b) for i, a in enumerate(every) for b in every[i + 1:])
        assert closest == pytest.approx(1.5) and closest >= f.min_separation_m


def test_gvac_fly_refuses_a_follower_under_the_figure8s_floor_before_any_process(tmp_path):
    """The figure eight flies 2 m up: a follower 1.5 m down would be 0.5 m up. Refused, exit 2,
    nothing written."""
    import subprocess
    import sys
    f = _write(tmp_path, "leader: {scenario: figure8}\nfollowers: [{offset_m: [0.0, 2.0, 1.5], frame: world}]\n")
    r = subprocess.run([sys.executable, "-m", "gvac", "fly", "--formation", str(f), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "followers[0].offset_m[2]: 1.5 m down from a leader whose path goes as low as 2.00 m" in r.stderr
    assert not (tmp_path / "o").exists()
