"""Layouts: the spec's spawn rules, the public scenario sets, rejection of broken files, atomic saving."""

from __future__ import annotations

import copy
import json
import re

import numpy as np
import pytest
from scipy.spatial.distance import cdist, pdist

from stapp_sb3.envs import raw_env
from stapp_sb3.envs.scenario import (
    Layout,
    ScenarioError,
    generate_scenarios,
    load_scenarios,
    parse_layout,
    save_scenarios,
    write_json_atomic,
)

# The spec's "Spawning" rules at the default sizes: (half-width of the spawn box, minimum distances).
THREAT_BOX, TARGET_BOX, UAV_BOX = 0.8, 0.9, 1.0
THREAT_THREAT = 2 * 0.15 + 0.05
TARGET_THREAT, TARGET_TARGET = 0.15 + 0.10 + 0.05, 2 * 0.10
UAV_THREAT, UAV_UAV, UAV_TARGET = 0.15 + 0.05 + 0.05, 4 * 0.05, 0.10 + 0.05


def _min_gap(points):
    return pdist(points).min() if len(points) > 1 else np.inf


def _assert_spawn_rules(uavs, targets, threats):
    assert np.abs(threats).max(initial=0) <= THREAT_BOX
    assert np.abs(targets).max() <= TARGET_BOX
    assert np.abs(uavs).max() <= UAV_BOX
    assert _min_gap(threats) >= THREAT_THREAT
    assert _min_gap(targets) >= TARGET_TARGET
    assert _min_gap(uavs) >= UAV_UAV
    if len(threats):
        assert cdist(targets, threats).min() >= TARGET_THREAT
        assert cdist(uavs, threats).min() >= UAV_THREAT
    assert cdist(uavs, targets).min() >= UAV_TARGET


@pytest.mark.parametrize(("n_uavs", "n_threats", "n_seeds"), [(3, 2, 300), (5, 4, 200), (10, 4, 100)])
def test_random_layouts_keep_the_spawn_rules(n_uavs, n_threats, n_seeds):
    env = raw_env(n_uavs=n_uavs, n_threats=n_threats)
    for seed in range(n_seeds):
        env.reset(seed=seed)
        _assert_spawn_rules(env.uav_positions, env.target_positions, env.threat_positions)


def test_n50_layout_keeps_the_spawn_rules():
    env = raw_env(n_uavs=50, n_threats=4)
    env.reset(seed=0)
    _assert_spawn_rules(env.uav_positions, env.target_positions, env.threat_positions)


def test_spawn_boxes_are_filled():
    # Uniform sampling reaches near the corners of each box, so the boxes are not smaller than the spec's.
    env = raw_env(n_uavs=5, n_threats=4)
    uavs, targets, threats = [], [], []
    for seed in range(200):
        env.reset(seed=seed)
        uavs.append(env.uav_positions)
        targets.append(env.target_positions)
        threats.append(env.threat_positions)
    for points, box in ((uavs, UAV_BOX), (targets, TARGET_BOX), (threats, THREAT_BOX)):
        stacked = np.concatenate(points)
        assert np.abs(stacked).max() > 0.97 * box
        np.testing.assert_allclose(stacked.mean(axis=0), [0.0, 0.0], atol=0.05)


def test_crowded_counts_fail_with_a_message(monkeypatch):
    monkeypatch.setattr("stapp_sb3.envs.scenario._MAX_RESTARTS", 2)
    with pytest.raises(ValueError, match="too crowded"):
        raw_env(n_uavs=3, n_threats=40).reset(seed=0)


# --- public sets ----------------------------------------------------------------------------------------------------


def test_public_sets_load_and_run(public_scenario_files):
    action_rng = np.random.default_rng(0)
    for path in public_scenario_files:
        scenario_set = load_scenarios(path)
        document = json.loads(path.read_text())
        assert len(scenario_set) == len(document["scenarios"])
        env = raw_env(n_uavs=scenario_set.n_uavs, n_targets=scenario_set.n_targets, n_threats=scenario_set.n_threats)
        for layout, entry in zip(scenario_set.layouts, document["scenarios"]):
            _, infos = env.reset(options={"scenario": entry})
            assert infos["uav_0"]["scenario_id"] == entry["id"] == layout.id
            np.testing.assert_array_equal(env.uav_positions, entry["agents"])
            np.testing.assert_array_equal(env.target_positions, entry["targets"])
            env.reset(options={"scenario": layout})
            for _ in range(3):
                if env.agents:
                    env.step({agent: action_rng.uniform(-1, 1, 2) for agent in env.agents})
        assert scenario_set.moving == ("moving" in path.name)


def test_public_sets_follow_the_spawn_rules(public_scenario_files):
    for path in public_scenario_files:
        for layout in load_scenarios(path).layouts:
            _assert_spawn_rules(layout.agents, layout.targets, layout.threats)


# --- broken files ---------------------------------------------------------------------------------------------------


def _set_field(document, field, value):
    document["scenarios"][1][field] = value


def _break_counts(document, field, count):
    document["scenarios"][1][field] = document["scenarios"][1][field][:count]


BROKEN_DOCUMENTS = [
    (lambda d: d.update(format="stapp-scenarios/2"), "format"),
    (lambda d: d.pop("format"), "format"),
    (lambda d: d.update(sizes=[0.05, 0.1, 0.15]), "sizes"),
    (lambda d: d["sizes"].update(agent=-0.05), r"sizes\.agent"),
    (lambda d: d["sizes"].update(target="NaN"), r"sizes\.target"),
    (lambda d: d["sizes"].update(threat=float("nan")), r"sizes\.threat"),
    (lambda d: d["sizes"].update(colour=1), "sizes: unknown key"),
    (lambda d: d.pop("scenarios"), "scenarios"),
    (lambda d: d.update(scenarios=[]), "scenarios"),
    (lambda d: d.update(scenarios={"a": 1}), "scenarios"),
    (lambda d: d["scenarios"].__setitem__(1, [1, 2]), r"scenarios\[1\]: expected an object"),
    (lambda d: d["scenarios"][1].pop("targets"), r"scenarios\[1\]\.targets: missing"),
    (lambda d: _set_field(d, "id", 7), r"scenarios\[1\]\.id"),
    (lambda d: _set_field(d, "speed", 7), r"scenarios\[1\]\.speed: unknown field"),
    (lambda d: _break_counts(d, "agents", 2), r"scenarios\[1\]\.targets: 3 targets but only 2 agents"),
    (lambda d: _break_counts(d, "targets", 2), r"scenarios\[1\]\.targets: 2 entries, but scenarios\[0\] has 3"),
    (lambda d: _break_counts(d, "threats", 1), r"scenarios\[1\]\.threats: 1 entries, but scenarios\[0\] has 2"),
    (lambda d: _set_field(d, "target_velocities", [[0.1, 0.0]]), r"scenarios\[1\]\.target_velocities: expected 3"),
]
for field in ("agents", "targets", "threats", "target_velocities"):
    BROKEN_DOCUMENTS += [
        (lambda d, f=field: _set_field(d, f, [[0.1, 0.2, 0.3]] * 3), rf"scenarios\[1\]\.{field}: expected a list"),
        (lambda d, f=field: _set_field(d, f, [0.1, 0.2]), rf"scenarios\[1\]\.{field}: expected a list"),
        (lambda d, f=field: _set_field(d, f, "0.1 0.2"), rf"scenarios\[1\]\.{field}: expected a list"),
        (lambda d, f=field: _set_field(d, f, {"x": 0.1}), rf"scenarios\[1\]\.{field}: expected a list"),
        (lambda d, f=field: _set_field(d, f, [[0.1, "NaN"]] * 3), rf"scenarios\[1\]\.{field}: expected a list"),
        (lambda d, f=field: _set_field(d, f, [[True, 0.2]] * 3), rf"scenarios\[1\]\.{field}: expected a list"),
        (lambda d, f=field: _set_field(d, f, [[0.1, None]] * 3), rf"scenarios\[1\]\.{field}: expected a list"),
        (lambda d, f=field: _set_field(d, f, [[0.1, float("nan")]] * 3), rf"scenarios\[1\]\.{field}: non-finite"),
        (lambda d, f=field: _set_field(d, f, [[float("inf"), 0.1]] * 3), rf"scenarios\[1\]\.{field}: non-finite"),
    ]


@pytest.fixture(scope="module")
def public_document(public_scenario_files):
    return json.loads(next(p for p in public_scenario_files if p.name == "public-n3d2.json").read_text())


@pytest.mark.parametrize(("breaking", "match"), BROKEN_DOCUMENTS)
def test_broken_scenario_file_names_file_and_field(tmp_path, public_document, breaking, match):
    document = copy.deepcopy(public_document)
    breaking(document)
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(document))  # NaN and Infinity are written as JSON's non-standard literals
    with pytest.raises(ScenarioError, match="^broken.json: .*" + match):
        load_scenarios(path)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b'{"format": "stapp-scenarios/1", "scenarios": [', "broken.json: not valid JSON"),
        (b"\xff\xfe not text", "broken.json: not valid JSON"),
        (b"[1, 2]", "broken.json: expected a JSON object"),
        (b"", "broken.json: not valid JSON"),
    ],
)
def test_not_a_scenario_document(tmp_path, content, match):
    path = tmp_path / "broken.json"
    path.write_bytes(content)
    with pytest.raises(ScenarioError, match=match):
        load_scenarios(path)


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="nowhere.json: no such file"):
        load_scenarios(tmp_path / "nowhere.json")


def test_scenario_error_is_a_value_error():
    assert issubclass(ScenarioError, ValueError)


# --- saving ---------------------------------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path):
    generated = generate_scenarios(4, seed=5, n_uavs=3, n_threats=2, target_speed=0.1)
    path = tmp_path / "sets" / "moving.json"
    save_scenarios(path, generated.layouts)
    loaded = load_scenarios(path)
    assert [layout.id for layout in loaded.layouts] == [f"gen5-{i:04d}" for i in range(4)]
    assert (loaded.n_uavs, loaded.n_targets, loaded.n_threats, loaded.moving) == (3, 3, 2, True)
    for before, after in zip(generated.layouts, loaded.layouts):
        for name in ("agents", "targets", "threats", "target_velocities"):
            np.testing.assert_allclose(getattr(after, name), getattr(before, name), atol=5e-7)
    assert list(tmp_path.joinpath("sets").iterdir()) == [path]


def test_static_set_has_no_target_velocities(tmp_path):
    path = tmp_path / "static.json"
    save_scenarios(path, generate_scenarios(2, seed=1).layouts)
    document = json.loads(path.read_text())
    assert document["format"] == "stapp-scenarios/1"
    assert all("target_velocities" not in entry for entry in document["scenarios"])
    assert not load_scenarios(path).moving


def test_generate_scenarios_is_seeded():
    first, again, other = (generate_scenarios(3, seed=s, n_uavs=4) for s in (2, 2, 3))
    for a, b in zip(first.layouts, again.layouts):
        np.testing.assert_array_equal(a.agents, b.agents)
    assert not np.array_equal(first.layouts[0].agents, other.layouts[0].agents)


def _bad_layout():
    layout = generate_scenarios(1, seed=0).layouts[0]
    layout.targets[1, 0] = np.nan
    return layout


def test_failed_validation_writes_nothing(tmp_path):
    path = tmp_path / "out.json"
    with pytest.raises(ScenarioError, match=re.escape(str(path)) + r": scenarios\[0\]\.targets: non-finite"):
        save_scenarios(path, [_bad_layout()])
    with pytest.raises(ScenarioError, match="scenarios"):
        save_scenarios(path, [])
    assert list(tmp_path.iterdir()) == []


def test_failed_save_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "out.json"
    save_scenarios(path, generate_scenarios(2, seed=0).layouts)
    good = path.read_bytes()
    with pytest.raises(ScenarioError):
        save_scenarios(path, [_bad_layout()])
    assert path.read_bytes() == good

    def failing_replace(source, destination):
        raise OSError("disk full")

    monkeypatch.setattr("stapp_sb3.envs.scenario.os.replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        save_scenarios(path, generate_scenarios(3, seed=1).layouts)
    assert path.read_bytes() == good
    assert list(tmp_path.iterdir()) == [path]


def test_write_json_atomic_unserialisable_writes_nothing(tmp_path):
    with pytest.raises(ValueError):
        write_json_atomic(tmp_path / "x.json", {"value": float("nan")})
    with pytest.raises(TypeError):
        write_json_atomic(tmp_path / "x.json", {"value": {1, 2}})
    assert list(tmp_path.iterdir()) == []


def _layout(**arrays):
    fields = {"agents": np.zeros((2, 2)), "targets": np.ones((1, 2)), "threats": np.empty((0, 2))}
    fields["target_velocities"] = np.zeros((1, 2))
    return Layout(**{**fields, **arrays}, id="x")


def test_parse_layout_accepts_a_layout():
    layout = _layout()
    assert parse_layout(layout) is layout


@pytest.mark.parametrize(
    ("arrays", "match"),
    [
        ({"agents": np.zeros((2, 3))}, r"scenario\.agents: expected an \(n, 2\) array"),
        ({"agents": np.zeros(4)}, r"scenario\.agents: expected an \(n, 2\) array"),
        ({"targets": np.empty((0, 2)), "target_velocities": np.empty((0, 2))}, r"scenario\.targets: expected"),
        ({"threats": np.full((1, 2), np.nan)}, r"scenario\.threats: non-finite"),
        ({"targets": np.ones((3, 2)), "target_velocities": np.zeros((3, 2))}, r"scenario\.targets: 3 targets"),
        ({"target_velocities": np.zeros((2, 2))}, r"scenario\.target_velocities: expected 1 pairs"),
    ],
)
def test_parse_layout_checks_a_layout_object(arrays, match):
    with pytest.raises(ScenarioError, match=match):
        parse_layout(_layout(**arrays))
