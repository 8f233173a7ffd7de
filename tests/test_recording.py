"""MCAP recording: round trip, simulation time, the file's structure, damaged files, atomic writes, the CLI."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stapp_sb3.cli import main
from stapp_sb3.envs.mutapp import raw_env
from stapp_sb3.envs.scenario import load_scenarios
from stapp_sb3.policy import RandomPolicy
from stapp_sb3.recording import (
    RecordingError,
    read_mcap,
    record_episodes,
    render_episode,
    topics,
    write_mcap,
)
from stapp_sb3.rollout import run_episode

MAX_STEPS = 12
N_EPISODES = 3


@pytest.fixture(scope="module")
def scenario_file(scenario_dir: Path) -> Path:
    return scenario_dir / "public-n3d2.json"


@pytest.fixture(scope="module")
def env() -> raw_env:
    return raw_env(n_uavs=3, n_threats=2, max_steps=MAX_STEPS, action_noise=0.01)


@pytest.fixture(scope="module")
def records(env: raw_env, scenario_file: Path) -> list:
    layouts = load_scenarios(scenario_file).layouts[:N_EPISODES]
    policy = RandomPolicy(seed=5)
    return [run_episode(env, policy, layout, seed=5 if i == 0 else None) for i, layout in enumerate(layouts)]


def _metadata(env: raw_env) -> dict:
    return {"env_config": env.config, "policy": "random", "seed": 5, "scenarios": "public-n3d2.json"}


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory, env: raw_env, records: list) -> Path:
    path = tmp_path_factory.mktemp("mcap") / "episodes.mcap"
    write_mcap(path, records, _metadata(env))
    return path


def _assert_same_episode(replayed, record) -> None:
    assert replayed.scenario_id == record.id
    assert replayed.completed == record.completed
    assert replayed.steps == record.steps
    for name in (
        "agents",
        "targets",
        "threats",
        "rewards",
        "r1",
        "r2",
        "r3",
        "agent_agent_collisions",
        "agent_threat_collisions",
        "covered_by",
        "path_lengths",
    ):
        np.testing.assert_array_equal(getattr(replayed, name), getattr(record, name), err_msg=name)


def test_round_trip_every_step(recording: Path, records: list, env: raw_env) -> None:
    episodes = read_mcap(recording)
    assert [episode.index for episode in episodes] == list(range(N_EPISODES))
    for replayed, record in zip(episodes, records, strict=True):
        _assert_same_episode(replayed, record)
        assert replayed.env_config == env.config
        assert (replayed.policy, replayed.seed, replayed.scenarios) == ("random", 5, "public-n3d2.json")
    # The random policy with action noise moves the UAVs at every step: a mix-up of frames would show.
    assert all(np.all(np.diff(record.agents, axis=0) != 0) for record in records)


def test_round_trip_matches_stapp_evaluate_trajectories(tmp_path: Path, scenario_file: Path) -> None:
    scenarios = tmp_path / "three.json"
    document = json.loads(scenario_file.read_text())
    scenarios.write_text(json.dumps({**document, "scenarios": document["scenarios"][:3]}))
    result, recording = tmp_path / "result.json", tmp_path / "result.mcap"
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "random",
                "--scenarios",
                str(scenarios),
                "--max-steps",
                str(MAX_STEPS),
                "--seed",
                "2",
                "--out",
                str(result),
                "--mcap",
                str(recording),
            ]
        )
        == 0
    )
    episodes = json.loads(result.read_text())["episodes"]
    replayed = read_mcap(recording)
    assert len(replayed) == len(episodes) == 3
    for episode, evaluated in zip(replayed, episodes, strict=True):
        assert (episode.scenario_id, episode.steps, episode.completed) == (
            evaluated["id"],
            evaluated["steps"],
            evaluated["completed"],
        )
        assert episode.agents.tolist() == evaluated["agents"]
        assert episode.targets.tolist() == evaluated["targets"]
        assert int(episode.agent_threat_collisions.sum()) == evaluated["agent_threat_collisions"]
    assert (replayed[0].policy, replayed[0].seed, replayed[0].scenarios) == ("random", 2, str(scenarios))


def test_log_times_are_consecutive_simulation_time(recording: Path, records: list, env: raw_env) -> None:
    dt_ns = round(env.dt * 1e9)
    episodes = read_mcap(recording)
    start = 0
    for episode, record in zip(episodes, records, strict=True):
        np.testing.assert_array_equal(episode.log_times, (start + np.arange(record.steps + 1)) * dt_ns)
        start += record.steps + 1
    from mcap.reader import make_reader

    with open(recording, "rb") as stream:
        log_times = [message.log_time for _, _, message in make_reader(stream).iter_messages(log_time_order=False)]
    assert log_times == sorted(log_times), "messages are written in time order"
    assert log_times[0] == 0 and log_times[-1] == (start - 1) * dt_ns  # simulation time, not wall-clock time


def test_summary_and_every_message_decodes(recording: Path, records: list) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    class Json:
        def decoder_for(self, encoding, schema):
            return json.loads if encoding == "json" else None

    with open(recording, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory(), Json()])
        summary = reader.get_summary()
        decoded = [(channel.topic, message) for _, channel, _, message in reader.iter_decoded_messages()]
        metadata = {record.name: record.metadata for record in reader.iter_metadata()}
    frames = sum(record.steps + 1 for record in records)
    steps = sum(record.steps for record in records)
    assert summary.statistics.message_count == frames + steps + N_EPISODES == len(decoded)
    assert len(summary.chunk_indexes) == N_EPISODES
    schema_names = {summary.schemas[channel.schema_id].name: channel.topic for channel in summary.channels.values()}
    assert schema_names == {
        "foxglove.SceneUpdate": "/scene",
        "stapp.StepMetrics": "/metrics",
        "stapp.Episode": "/episode",
    }
    assert metadata[topics.RECORDING_METADATA]["episodes"] == str(N_EPISODES)
    metrics = [message for topic, message in decoded if topic == "/metrics"]
    assert metrics[0]["r2"][1] == records[0].r2[0, 1] and metrics[0]["reward"][2] == records[0].rewards[0, 2]
    assert metrics[0]["targets_covered"] == int((records[0].covered_by[0] >= 0).sum())


def test_scene_entities(recording: Path, records: list, env: raw_env) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(recording, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        updates = [message for _, _, _, message in reader.iter_decoded_messages(topics="/scene")]
    last = updates[records[0].steps]  # the last frame of episode 0
    by_id = {entity.id: entity for entity in last.entities}
    assert set(by_id) == {"uav_0", "uav_1", "uav_2", "target_0", "target_1", "target_2", "threat_0", "threat_1"}
    for entity in last.entities:
        assert {entry.key: entry.value for entry in entity.metadata}["episode"] == "0"
        for shape in [*entity.spheres, *entity.cylinders]:
            assert shape.pose.orientation.w == 1.0
    uav = by_id["uav_1"]
    assert uav.texts[0].text == "uav_1"
    assert uav.lines[0].type == 0  # LineStrip
    for i in range(3):  # the path so far: every position from the layout to this frame
        path = [[point.x, point.y] for point in by_id[f"uav_{i}"].lines[0].points]
        assert path == records[0].agents[:, i].tolist()
    middle = updates[5].entities[0]
    assert [[point.x, point.y] for point in middle.lines[0].points] == records[0].agents[:6, 0].tolist()
    disc, critical_area = by_id["threat_0"].cylinders  # the critical area shows as a ring of width sigma
    assert critical_area.size.x - disc.size.x == pytest.approx(2 * env.sigma)
    assert critical_area.color.a < disc.color.a and critical_area.size.z < disc.size.z
    assert updates[0].deletions and not last.deletions  # each episode starts from an empty scene


def test_target_colour_shows_the_covering_uav(tmp_path: Path, env: raw_env, records: list) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    record = dataclasses.replace(records[0], covered_by=records[0].covered_by.copy())
    record.covered_by[0] = [2, -1, 0]
    write_mcap(tmp_path / "covered.mcap", [record], _metadata(env))
    with open(tmp_path / "covered.mcap", "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        frame = [message for _, _, _, message in reader.iter_decoded_messages(topics="/scene")][1]
    colours = {e.id: e.cylinders[0].color for e in frame.entities if e.id.startswith("target")}
    uavs = {e.id: e.spheres[0].color for e in frame.entities if e.id.startswith("uav")}
    assert (colours["target_0"].r, colours["target_0"].g) == (uavs["uav_2"].r, uavs["uav_2"].g)
    assert (colours["target_2"].r, colours["target_2"].g) == (uavs["uav_0"].r, uavs["uav_0"].g)
    assert colours["target_1"].r == colours["target_1"].g == colours["target_1"].b  # uncovered: grey


def _plain_scene_type() -> type:
    """benchmarks/mcap_write.py's PlainScene: every frame a whole SceneUpdate of foxglove-sdk messages, encoded by the
    SDK (the reference the writer's hand-framed bytes are held to, and the benchmark's peer)."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "mcap_write.py"
    spec = importlib.util.spec_from_file_location("mcap_write", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.PlainScene


def _synthetic_episode(record, steps: int, n_uavs: int, n_targets: int, n_threats: int, seed: int, moving: bool):
    """``record`` with random positions and coverage (every UAV, and none, covering some target) over ``steps``."""
    generator = np.random.default_rng(seed)
    agents = generator.uniform(-1.0, 1.0, (steps + 1, n_uavs, 2))
    if moving:
        targets = generator.uniform(-1.0, 1.0, (steps + 1, n_targets, 2))
    else:
        targets = np.repeat(generator.uniform(-1.0, 1.0, (1, n_targets, 2)), steps + 1, axis=0)
    covered_by = generator.integers(-1, n_uavs, (steps, n_targets))
    threats = generator.uniform(-1.0, 1.0, (n_threats, 2))
    rewards = np.zeros((steps, n_uavs))  # steps counts the rewards
    return dataclasses.replace(
        record, agents=agents, targets=targets, threats=threats, covered_by=covered_by, rewards=rewards
    )


def _scene_shapes(records: list) -> dict:
    """Episodes whose frames take every shape a SceneUpdate has, with the env config each is written under."""
    n3 = raw_env(n_uavs=3, n_threats=2, max_steps=MAX_STEPS, action_noise=0.01).config
    # N = 3, long enough for every UAV's path to pass 16 KiB (3-byte lengths); zero coordinates take no bytes.
    long = _synthetic_episode(records[0], 1200, 3, 3, 2, seed=3, moving=False)
    long.agents[1, 0] = [0.0, 0.0]
    long.agents[2, 1, 0] = -0.0
    long.agents[3, 2, 1] = 0.0
    long.targets[5:, 1] = [0.0, 0.25]  # a static target that moves once
    long.targets[:, 2] = [0.0, 0.0]
    long.threats[1] = [0.0, -0.5]
    # N = 10 as the env flies it (public-n10d4, random policy), coverage drawn so that all ten colours show.
    n10_env = raw_env(n_uavs=10, n_threats=4, max_steps=40)
    layout = load_scenarios("public-n10d4").layouts[0]
    flown = run_episode(n10_env, RandomPolicy(seed=1), layout, seed=1)
    n10 = dataclasses.replace(flown, covered_by=np.random.default_rng(4).integers(-1, 10, flown.covered_by.shape))
    # N = 12: two-digit labels, the palette's colours wrapping round, moving targets; sigma 0 (no critical ring).
    n12_env = raw_env(n_uavs=12, n_threats=3, sigma=0.0, target_speed=0.05).config
    n12 = _synthetic_episode(records[0], 30, 12, 12, 3, seed=5, moving=True)
    # No threats, one target, a one-step episode.
    bare = _synthetic_episode(records[0], 1, 2, 1, 0, seed=6, moving=False)
    bare_env = raw_env(n_uavs=2, n_targets=1, n_threats=0).config
    return {
        "n3-long-paths": (n3, 4, long),
        "n10-flown": (n10_env.config, 0, n10),
        "n12-sigma0-moving-targets": (n12_env, 12, n12),
        "no-threats-one-step": (bare_env, 1234, bare),
    }


def test_scene_bytes_are_the_sdk_encoding(records: list) -> None:
    """The writer frames each SceneUpdate by hand from encoded parts: every frame's bytes must be the SDK's
    ``SceneUpdate(...).encode()`` of the whole message, for every shape of frame: the first one (deleting the previous
    episode's entities) and the rest, paths from one point to 3-byte lengths, zero coordinates, covered and uncovered
    targets in every colour, static and moving targets, threats with and without the critical ring, and none."""
    from stapp_sb3.recording import writer

    plain_scene = _plain_scene_type()
    sizes = {}
    for name, (env_config, index, record) in _scene_shapes(records).items():
        style = writer._Style(env_config)
        hand, plain = writer._EpisodeScene(style, index, record), plain_scene(style, index, record)
        for step in range(record.steps + 1):
            frame = hand.update(step)
            assert frame == plain.update(step), f"{name}, frame {step}"
        sizes[name] = len(frame)
    assert sizes["n3-long-paths"] > 3 * 2**14  # each UAV's path over 16 KiB: 3-byte lengths


def _pymcap_cli() -> str:
    beside_python = Path(sys.executable).with_name("pymcap-cli")
    found = str(beside_python) if beside_python.is_file() else shutil.which("pymcap-cli")
    if found is None:
        pytest.skip("pymcap-cli is not installed (pip install pymcap-cli, or the dev extra)")
    return found


def test_independent_validator_pymcap_cli_doctor(recording: Path) -> None:
    result = subprocess.run([_pymcap_cli(), "doctor", str(recording)], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "passed MCAP doctor checks" in result.stdout
    damaged = recording.with_name("damaged-for-doctor.mcap")
    damaged.write_bytes(recording.read_bytes()[: recording.stat().st_size // 2])
    result = subprocess.run([_pymcap_cli(), "doctor", str(damaged)], capture_output=True, text=True, check=False)
    assert result.returncode != 0, "the validator must be able to fail"


def _chunk_ends(path: Path) -> list[int]:
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    return sorted(chunk.chunk_start_offset + chunk.chunk_length for chunk in chunks)


@pytest.mark.parametrize("fraction", [0.0, 0.001, 0.2, 0.4, 0.6, 0.8, 0.99, 0.999])
def test_truncated_file_lists_the_intact_episodes(
    tmp_path: Path, recording: Path, records: list, fraction: float
) -> None:
    data = recording.read_bytes()
    cut = int(len(data) * fraction)
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(data[:cut])
    with pytest.raises(RecordingError, match=r"truncated\.mcap") as caught:
        read_mcap(truncated)
    # One chunk per episode: exactly the episodes whose chunk ends before the cut survive.
    expected = sum(end <= cut for end in _chunk_ends(recording))
    assert [episode.index for episode in caught.value.episodes] == list(range(expected))
    for replayed, record in zip(caught.value.episodes, records[: len(caught.value.episodes)], strict=True):
        _assert_same_episode(replayed, record)


def test_every_flipped_byte_is_reported(tmp_path: Path, recording: Path, records: list) -> None:
    data = recording.read_bytes()
    flipped = tmp_path / "flipped.mcap"
    chunk_ends = _chunk_ends(recording)
    for offset in range(0, len(data), max(1, len(data) // 150)):
        damaged = bytearray(data)
        damaged[offset] ^= 0x5A
        flipped.write_bytes(bytes(damaged))
        with pytest.raises(RecordingError, match=r"flipped\.mcap") as caught:
            read_mcap(flipped)
        for replayed in caught.value.episodes:  # whatever is listed is exactly what was written
            _assert_same_episode(replayed, records[replayed.index])
        if offset >= chunk_ends[0]:  # damage after episode 0's chunk leaves episode 0 readable
            assert [e.index for e in caught.value.episodes][:1] == [0], f"episode 0 lost by a flip at {offset}"


def test_not_an_mcap_file(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("not an MCAP file\n")
    with pytest.raises(RecordingError, match=r"notes\.mcap") as caught:
        read_mcap(path)
    assert caught.value.episodes == []


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path, env: raw_env, records: list) -> None:
    path = tmp_path / "out.mcap"
    path.write_bytes(b"previous content")
    broken = dataclasses.replace(records[1], r2=records[1].r2[:2])  # fails mid-file, after episode 0 is written
    with pytest.raises(ValueError, match="shorter"):
        write_mcap(path, [records[0], broken], _metadata(env))
    with pytest.raises(ValueError, match="seed"):
        write_mcap(path, records, {**_metadata(env), "seed": "five"})
    with pytest.raises(ValueError, match="scenarios"):
        write_mcap(path, records, {"env_config": env.config, "policy": "random", "seed": 1})
    with pytest.raises(ValueError, match="unknown env argument 'n_drones'"):
        write_mcap(path, records, {**_metadata(env), "env_config": {"n_drones": 3}})
    assert path.read_bytes() == b"previous content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mcap"]


def test_private_context_sends_nothing_to_other_writers(tmp_path: Path, env: raw_env, records: list) -> None:
    import foxglove
    from mcap.reader import make_reader

    other = tmp_path / "default-context.mcap"
    with foxglove.open_mcap(other):  # a writer on the SDK's default context, open during the recording
        write_mcap(tmp_path / "ours.mcap", records[:1], _metadata(env))
    with open(other, "rb") as stream:
        assert make_reader(stream).get_summary().statistics.message_count == 0


def test_record_episodes_and_a_partial_env_config(tmp_path: Path, env: raw_env, scenario_file: Path) -> None:
    layouts = load_scenarios(scenario_file).layouts[:2]
    records = record_episodes(tmp_path / "r.mcap", env, RandomPolicy(seed=1), layouts, seed=3)
    episodes = read_mcap(tmp_path / "r.mcap")
    assert [e.scenario_id for e in episodes] == [layout.id for layout in layouts]
    assert (episodes[0].policy, episodes[0].seed, episodes[0].env_config) == ("random", 3, env.config)
    _assert_same_episode(episodes[1], records[1])
    write_mcap(
        tmp_path / "partial.mcap", records, {"env_config": {"dt": 0.05}, "policy": "p", "seed": None, "scenarios": None}
    )
    replayed = read_mcap(tmp_path / "partial.mcap")[1]
    assert replayed.env_config == {**raw_env().config, "dt": 0.05}
    assert replayed.log_times[0] == (records[0].steps + 1) * 50_000_000


def test_render_gif_and_png_frames(tmp_path: Path, recording: Path, records: list) -> None:
    from PIL import Image

    episode = read_mcap(recording)[1]
    gif = render_episode(episode, tmp_path / "episode.gif")
    with Image.open(gif) as image:
        assert image.n_frames == records[1].steps + 1
    folder = render_episode(episode, tmp_path / "frames")
    assert len(list(folder.glob("frame_*.png"))) == records[1].steps + 1
    with pytest.raises(ValueError, match=r"\.gif file or a folder"):
        render_episode(episode, tmp_path / "episode.mp4")


def test_cli_record_then_replay(tmp_path: Path, scenario_file: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "cli.mcap"
    assert (
        main(
            [
                "record",
                "--policy",
                "random",
                "--scenarios",
                str(scenario_file),
                "--out",
                str(out),
                "--first",
                "2",
                "--seed",
                "4",
                "--max-steps",
                "6",
            ]
        )
        == 0
    )
    assert "2 episodes" in capsys.readouterr().out
    assert main(["replay", str(out), "--episode", "1", "--out", str(tmp_path / "one.gif")]) == 0
    printed = capsys.readouterr().out
    assert "s101-0000" in printed and "s101-0001" in printed and (tmp_path / "one.gif").is_file()
    assert main(["replay", str(out), "--episode", "7", "--out", str(tmp_path / "x.gif")]) == 2
    assert "--episode 7" in capsys.readouterr().err
    assert (
        main(["record", "--policy", "random", "--scenarios", str(scenario_file), "--out", str(out), "--first", "1000"])
        == 2
    )


def test_cli_replay_of_a_truncated_file(tmp_path: Path, recording: Path, capsys: pytest.CaptureFixture) -> None:
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(recording.read_bytes()[: _chunk_ends(recording)[1] + 5])
    assert main(["replay", str(truncated)]) == 1
    captured = capsys.readouterr()
    assert "cut.mcap" in captured.err and "intact episodes: 0, 1" in captured.err
    assert len(captured.out.splitlines()) == 3  # the header and the two intact episodes


def _with_header_change(monkeypatch: pytest.MonkeyPatch, path: Path, records: list, env: raw_env, change) -> Path:
    """A recording of ``records`` whose episode 1 has a header changed by ``change`` (its messages as written)."""
    from stapp_sb3.recording import writer

    original = writer._episode_header

    def changed_header(index, *args):
        header = original(index, *args)
        return {**header, **change} if index == 1 else header

    monkeypatch.setattr(writer, "_episode_header", changed_header)
    write_mcap(path, records, _metadata(env))
    monkeypatch.undo()
    return path


def test_a_header_claiming_a_billion_steps_allocates_by_the_file(
    tmp_path: Path, records: list, env: raw_env, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tracemalloc

    claims = _with_header_change(monkeypatch, tmp_path / "claims.mcap", records, env, {"steps": 10**9})
    tracemalloc.start()
    try:
        with pytest.raises(RecordingError, match=r"claims\.mcap: .*episodes \[1\] lack frames or steps") as caught:
            read_mcap(claims)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20, f"{peak / 2**20:.0f} MiB to read a {claims.stat().st_size} B file"
    assert [episode.index for episode in caught.value.episodes] == [0, 2]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"dt_ns": 0}, "dt_ns 0 in its header, expected an integer >= 1"),
        ({"dt_ns": -5}, "dt_ns -5 in its header"),
        ({"steps": "many"}, "steps 'many' in its header"),
        ({"start_time_ns": None}, "start_time_ns None in its header"),
    ],
)
def test_a_bad_time_base_loses_only_its_episode(
    tmp_path: Path, records: list, env: raw_env, monkeypatch: pytest.MonkeyPatch, capsys, change, message
) -> None:
    path = _with_header_change(monkeypatch, tmp_path / "bad.mcap", records, env, change)
    with pytest.raises(RecordingError, match=rf"bad\.mcap: .*episode 1: {message}") as caught:
        read_mcap(path)
    for replayed in caught.value.episodes:
        _assert_same_episode(replayed, records[replayed.index])
    assert [episode.index for episode in caught.value.episodes] == [0, 2]
    assert main(["replay", str(path)]) == 1
    captured = capsys.readouterr()
    assert (
        len(captured.err.splitlines()) == 1 and "bad.mcap" in captured.err and "intact episodes: 0, 2" in captured.err
    )


def test_a_directory_is_a_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder = tmp_path / "episodes.mcap"
    folder.mkdir()
    with pytest.raises(RecordingError, match=r"episodes\.mcap: cannot read it \(Is a directory\)"):
        read_mcap(folder)
    assert main(["replay", str(folder)]) == 1
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and str(folder) in error


def test_cli_record_flies_random_layouts_with_episodes_as_evaluate_does(tmp_path: Path, capsys) -> None:
    out = tmp_path / "random.mcap"
    assert (
        main(["record", "--policy", "matd3-assign-n5d4", "--episodes", "2", "--max-steps", "4", "--out", str(out)]) == 0
    )
    assert "2 episodes" in capsys.readouterr().out
    episodes = read_mcap(out)
    assert len(episodes) == 2 and episodes[0].agents.shape[1] == 5  # the model's own N, as its manifest records it
    assert main(["record", "--policy", "random", "--out", str(out)]) == 2
    assert "give exactly one of --scenarios FILE|NAME and --episodes N" in capsys.readouterr().err
    assert main(["record", "--policy", "random", "--episodes", "2", "--first", "1", "--out", str(out)]) == 2
