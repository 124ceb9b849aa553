"""Bad inputs on the config and artifact side (issue 9): every one is a ConfigError or a
StoreError whose one-line message names the bad value or file and says what is allowed, or an
acceptance documented here (``ACCEPTED``). Nothing is accepted silently.

The cases are data: (what to call, the error class, strings the message must contain).
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from experiment_helpers import expect
from fakes import LineWorld
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from soda_bench.agents.features import FeatureMap
from soda_bench.agents.gng import (
    EquilibriumGNG,
    GNGConfig,
    gng_config,
    load_gng,
    load_gng_bytes,
)
from soda_bench.agents.options import OptionConfig
from soda_bench.agents.sarsa import SarsaConfig
from soda_bench.agents.soda import SodaAgent
from soda_bench.errors import ConfigError, StoreError
from soda_bench.experiments.analysis import stats
from soda_bench.experiments.design import config as C
from soda_bench.experiments.lineup import sb3, zoo
from soda_bench.experiments.running import gng_train
from soda_bench.experiments.running.single_run import train_agent
from soda_bench.measure import verify
from soda_bench.measure.bench import bench
from soda_bench.measure.projection import project

QUICK = C.PRESETS["quick"]
RAGGED = "name: ragged\ngrid:\n#####\n#S.G#\n####\n"  # the last row is one cell short


# ---------------------------------------------------------------------- ExperimentConfig fields
FIELD_CASES = [
    # (field values, needles): the value and what is allowed
    ({"n_gngs": 0}, ["n_gngs=0", "integer from 1"]),
    ({"n_gngs": -1}, ["n_gngs=-1", "integer from 1"]),
    ({"n_gngs": True}, ["n_gngs=True", "integer"]),
    ({"n_gngs": 2.0}, ["n_gngs=2.0", "integer"]),
    ({"n_gngs": "2"}, ["n_gngs='2'", "integer"]),
    ({"n_gngs": None}, ["n_gngs=None", "integer"]),
    ({"n_gngs": 2**40}, ["n_gngs=1099511627776", "to 2147483647"]),
    ({"gng_steps": 0}, ["gng_steps=0"]),
    ({"gng_steps": 1.5}, ["gng_steps=1.5"]),
    ({"runs_per_gng": 1001}, ["runs_per_gng=1001", "to 1000", "run seeds"]),
    ({"runs_per_gng": 0}, ["runs_per_gng=0"]),
    ({"episodes": 0}, ["episodes=0", "integer from 1"]),
    ({"episodes": False}, ["episodes=False"]),
    ({"episodes": math.nan}, ["episodes=nan", "integer"]),
    ({"episodes": math.inf}, ["episodes=inf", "integer"]),
    ({"episodes": 10**10}, ["episodes=10000000000", "to 2147483647"]),
    ({"max_episode_steps": 0}, ["max_episode_steps=0"]),
    ({"seed": -1}, ["seed=-1", "integer from 0"]),
    ({"seed": 2.5}, ["seed=2.5"]),
    ({"seed": 2**31}, ["seed=2147483648"]),
    ({"checkpoint_every": 0}, ["checkpoint_every=0"]),
    ({"workers": -1}, ["workers=-1", "0: all cores"]),
    ({"workers": 5000}, ["workers=5000", "to 4096"]),
    ({"video_frames": -1}, ["video_frames=-1", "0: none"]),
    ({"video_frames": 10**6}, ["video_frames=1000000", "to 100000"]),
    ({"budget_steps": -5}, ["budget_steps=-5"]),
    ({"budget_steps": 10**13}, ["budget_steps=10000000000000"]),
    ({"budget_steps": 1.0}, ["budget_steps=1.0"]),
    ({"gng_config": "big"}, ["gng_config='big'", "'literal', 'calibrated'"]),
    ({"gng_config": 3}, ["gng_config=3"]),
    ({"backend": "slurm"}, ["backend='slurm'", "'local', 'ray'"]),
    ({"backend": None}, ["backend=None"]),
    ({"conditions": ()}, ["conditions=()", "distinct agent names", "MODULE:ATTR"]),
    ({"conditions": ("A3",)}, ["conditions=('A3',)", "unknown agent 'A3'", "A0, A1"]),
    ({"conditions": ("A0", "A0")}, ["conditions=('A0', 'A0')", "distinct"]),
    ({"conditions": "A1"}, ["conditions='A1'", "a list"]),
    ({"conditions": (1,)}, ["conditions=(1,)"]),
    ({"conditions": ("dqn",)}, ["budget_steps", "stable-baselines3"]),
    (
        {"conditions": ("dqn",), "budget_steps": 10, "seed": 10**7},
        ["seed=10000000", "up to 4294967295"],
    ),
    ({"n_gngs": 10_000, "runs_per_gng": 1000}, ["20000000 runs", "at most 1000000"]),
    ({"name": ""}, ["name=''", "one-line string"]),
    ({"name": "a\nb"}, ["name='a\\nb'", "one-line"]),
    ({"name": 5}, ["name=5"]),
    ({"name": "x" * 300}, ["name=", "1 to 200"]),
    ({"layout": "nowhere"}, ["layout='nowhere'", "not a shipped layout"]),
    ({"layout": ""}, ["layout=''", "shipped layout name"]),
    ({"layout": 3}, ["layout=3", "shipped layout name"]),
    ({"layout": RAGGED}, ["ragged row '####'", "all rows must have the same length"]),
    ({"sarsa": {"alpha": 0.1}}, ["sarsa={'alpha': 0.1}", "SarsaConfig"]),
    ({"options": None}, ["options=None", "OptionConfig"]),
]


@pytest.mark.parametrize(("values", "needles"), FIELD_CASES)
def test_experiment_config_fields_are_checked_in_one_place(values, needles):
    expect(ConfigError, lambda: C.ExperimentConfig(**values), *needles)


NESTED_CASES = [
    (lambda: SarsaConfig(alpha=True), ["Sarsa alpha=True", "[0, 1]"]),
    (lambda: SarsaConfig(alpha=1.5), ["Sarsa alpha=1.5", "[0, 1]"]),
    (lambda: SarsaConfig(lam=-0.1), ["Sarsa lam=-0.1"]),
    (lambda: SarsaConfig(gamma=math.nan), ["Sarsa gamma=nan"]),
    (lambda: SarsaConfig(alpha="0.1"), ["Sarsa alpha='0.1'"]),
    (lambda: SarsaConfig(q_init=math.inf), ["Sarsa q_init=inf", "finite"]),
    (lambda: SarsaConfig(q_init=1e12), ["Sarsa q_init=1000000000000.0", "1e+09"]),
    (lambda: SarsaConfig(truncation_is_terminal="no"), ["truncation_is_terminal='no'", "True"]),
    (lambda: OptionConfig(tf_max_steps=0), ["tf_max_steps=0", "integer from 1"]),
    (lambda: OptionConfig(tf_max_steps=1.5), ["tf_max_steps=1.5"]),
    (lambda: OptionConfig(hc_max_steps=True), ["hc_max_steps=True"]),
    (lambda: OptionConfig(hc_max_steps=2**40), ["hc_max_steps=1099511627776"]),
    (lambda: OptionConfig(initial_hill_climb=1), ["initial_hill_climb=1", "True or False"]),
    (lambda: GNGConfig(lam=0), ["GNG lam=0"]),
    (lambda: GNGConfig(age_max=1.5), ["GNG age_max=1.5"]),
    (lambda: GNGConfig(alpha=True), ["GNG alpha=True", "[0, 1]"]),
    (lambda: GNGConfig(eps_b=2), ["GNG eps_b=2", "[0, 1]"]),
    (lambda: GNGConfig(error_threshold=-1.0), ["GNG error_threshold=-1.0", ">= 0"]),
    (lambda: GNGConfig(error_threshold=math.nan), ["GNG error_threshold=nan"]),
    (lambda: GNGConfig(name=""), ["GNG name=''"]),
    (lambda: gng_config("big"), ["unknown GNG configuration 'big'", "calibrated"]),
    (lambda: gng_config("literal", lamda=3), ["['lamda']", "known"]),
    (lambda: GNGConfig.from_json("[1]"), ["JSON object"]),
    (lambda: GNGConfig.from_json("{"), ["not JSON"]),
]


@pytest.mark.parametrize(("call", "needles"), NESTED_CASES)
def test_nested_configs_refuse_bad_values(call, needles):
    expect(ConfigError, call, *needles)


# ---------------------------------------------------------------------- --set FIELD=VALUE
OVERRIDE_CASES = [
    (["episodes=ten"], ["episodes='ten'", "integer"]),
    (["episodes=1e3"], ["episodes='1e3'", "integer"]),
    (["episodes=10.0"], ["episodes='10.0'", "integer"]),
    (["episodes="], ["episodes=''", "integer"]),
    (["episodes=-1"], ["episodes=-1", "integer from 1"]),
    (["episodes=99999999999"], ["episodes=99999999999", "to 2147483647"]),
    (["seed=1.5"], ["seed='1.5'"]),
    (["sarsa.alpha=x"], ["sarsa.alpha='x'", "a number"]),
    (["sarsa.alpha=nan"], ["Sarsa alpha=nan", "[0, 1]"]),
    (["sarsa.alpha=inf"], ["Sarsa alpha=inf"]),
    (["sarsa.alpha=2"], ["Sarsa alpha=2.0 is not allowed"]),
    (["sarsa.truncation_is_terminal=maybe"], ["'maybe'", "true or false"]),
    (["options.initial_hill_climb=2"], ["options.initial_hill_climb='2'", "true or false"]),
    (["options.tf_max_steps=0"], ["tf_max_steps=0"]),
    (["conditions=A0,A3"], ["conditions=('A0', 'A3')", "unknown agent 'A3'"]),
    (["conditions="], ["conditions=()"]),
    (["conditions=A1,A1"], ["conditions=('A1', 'A1')"]),
    (["sarsa=0.1"], ["sarsa='0.1'", "table of fields", "sarsa.alpha"]),
    (["sarsa.alfa=0.1"], ["['sarsa.alfa']", "known"]),
    (["sarsa.alpha.x=1"], ["['sarsa.alpha.x']"]),
    (["episode=3"], ["unknown field 'episode'", "known"]),
    (["preset=demo"], ["unknown field 'preset'", "--preset"]),
    (["layout=nowhere"], ["layout='nowhere'", "not a shipped layout"]),
    (["workers=-2"], ["workers=-2"]),
    (["backend=slurm"], ["backend='slurm'"]),
    (["name="], ["name=''"]),
    (["gng_config=big"], ["gng_config='big'"]),
    (["video_frames=-1"], ["video_frames=-1"]),
    (["conditions=dqn"], ["budget_steps"]),
    (["episodes"], ["'episodes' is not FIELD=VALUE"]),
    (["=3"], ["'=3' is not FIELD=VALUE"]),
    (["episodes=1", "episodes=2"], ["'episodes=2'", "already set to '1'"]),
]


@pytest.mark.parametrize(("items", "needles"), OVERRIDE_CASES)
def test_command_line_overrides_are_parsed_strictly(items, needles):
    expect(ConfigError, lambda: C.with_overrides(QUICK, C.parse_assignments(items)), *needles)


def test_overrides_of_the_wrong_shape():
    expect(ConfigError, lambda: C.parse_assignments("episodes=3"), "a list of FIELD=VALUE")
    expect(ConfigError, lambda: C.parse_assignments(None), "a list of FIELD=VALUE", "None")
    expect(ConfigError, lambda: C.parse_assignments([3]), "override 3")
    expect(ConfigError, lambda: C.with_overrides(QUICK, ["episodes=3"]), "a mapping")
    both = {"sarsa": "x", "sarsa.alpha": "0.1"}
    expect(ConfigError, lambda: C.with_overrides(QUICK, both), "sarsa is set twice")
    expect(ConfigError, lambda: C.with_overrides(QUICK, {3: "x"}), "strings, got 3")
    expect(ConfigError, lambda: C.preset("huge"), "unknown preset 'huge'", "quick")
    expect(ConfigError, lambda: C.preset(["quick"]), "unknown preset ['quick']")


# ---------------------------------------------------------------------- config files
FILE_CASES = [
    # (name, content, needles besides the file's name)
    ("dup.toml", "episodes = 1\nepisodes = 2\n", ["not valid TOML", "a key set twice"]),
    ("duptable.toml", "[sarsa]\nalpha = 0.1\n[sarsa]\nlam = 0.5\n", ["('sarsa',) twice"]),
    ("syntax.toml", "episodes = [", ["not valid TOML"]),
    ("deep.toml", "a = " + "[" * 50_000, ["not valid TOML"]),
    ("string.toml", 'episodes = "10"\n', ["episodes='10'", "integer, not a string"]),
    ("float.toml", "episodes = 10.0\n", ["episodes=10.0", "integer, not a float"]),
    ("bool.toml", "episodes = true\n", ["episodes=True", "integer, not a boolean"]),
    ("nan.toml", "[sarsa]\nalpha = nan\n", ["Sarsa alpha=nan", "[0, 1]"]),
    ("inf.toml", "[sarsa]\nq_init = inf\n", ["Sarsa q_init=inf"]),
    ("huge.toml", "episodes = 99999999999999\n", ["episodes=99999999999999"]),
    ("negative.toml", "seed = -1\n", ["seed=-1"]),
    ("date.toml", "seed = 1979-05-27\n", ["seed=datetime.date(1979, 5, 27)", "not a date"]),
    ("unknown.toml", "episode = 3\n", ["unknown field 'episode'"]),
    ("unknown_nested.toml", "[sarsa]\nalfa = 1\n", ["['sarsa.alfa']"]),
    ("not_table.toml", "sarsa = 3\n", ["sarsa=3", "table of fields"]),
    ("table_for_value.toml", "[episodes]\nx = 1\n", ["episodes is not a table"]),
    ("bad_preset.toml", 'preset = "huge"\n', ["unknown preset 'huge'", "quick"]),
    ("preset_type.toml", "preset = 3\n", ["unknown preset 3", "quick"]),
    ("empty.toml", "", ["sets nothing", "preset"]),
    ("comments.toml", "# nothing here\n", ["sets nothing"]),
    ("conditions.toml", 'conditions = ["A0", 3]\n', ["conditions=['A0', 3]", "strings"]),
    ("no_conditions.toml", "conditions = []\n", ["conditions=()"]),
    ("sb3_no_budget.toml", 'conditions = ["dqn"]\n', ["budget_steps"]),
    ("ragged_layout.toml", f"layout = {json.dumps(RAGGED)}\n", ["ragged row"]),
    ("dup.yaml", "episodes: 1\nepisodes: 2\n", ["the key 'episodes' is set twice", "lines 1"]),
    ("dup_nested.yaml", "sarsa:\n  alpha: 0.1\n  alpha: 0.2\n", ["'alpha' is set twice"]),
    ("dup_far.yml", "episodes: 1\nseed: 2\nepisodes: 1\n", ["'episodes' is set twice"]),
    ("list.yaml", "- 1\n- 2\n", ["top level must be a mapping", "not a list"]),
    ("scalar.yaml", "42\n", ["top level must be a mapping", "not an integer"]),
    ("empty.yaml", "", ["sets nothing"]),
    ("null.yaml", "~\n", ["sets nothing"]),
    ("syntax.yaml", "episodes: [1\n", ["not valid YAML", "line 2"]),
    ("key.yaml", "1: 2\n", ["field names must be strings"]),
    ("tag.yaml", "episodes: !!python/object/apply:os.system [ls]\n", ["not valid YAML"]),
    ("string.yaml", 'episodes: "10"\n', ["episodes='10'", "not a string"]),
    ("yes.yaml", "episodes: yes\n", ["episodes=True", "not a boolean"]),
    ("nan.yaml", "sarsa:\n  alpha: .nan\n", ["Sarsa alpha=nan"]),
    ("unknown.yaml", "sarsa:\n  alfa: 1\n", ["['sarsa.alfa']"]),
]


@pytest.mark.parametrize(("name", "content", "needles"), FILE_CASES)
def test_config_files_name_themselves_and_the_problem(tmp_path, name, content, needles):
    path = tmp_path / name
    path.write_text(content)
    expect(ConfigError, lambda: C.resolve(file=path), str(path), *needles)


BINARY_CASES = [
    ("png.toml", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR"),
    ("latin1.yaml", b'name: "caf\xe9"\n'),
    ("utf16.toml", "episodes = 3\n".encode("utf-16")),
    ("random.yml", bytes(np.random.default_rng(0).integers(0, 256, 64, dtype=np.uint8))),
]


@pytest.mark.parametrize(("name", "data"), BINARY_CASES)
def test_binary_and_non_utf8_files_are_one_line(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    expect(ConfigError, lambda: C.resolve(file=path), str(path), "not a UTF-8 text file")


def test_config_paths_that_are_no_config_file(tmp_path):
    expect(ConfigError, lambda: C.resolve(file=tmp_path / "nope.toml"), "does not exist")
    (tmp_path / "dir.toml").mkdir()
    expect(ConfigError, lambda: C.resolve(file=tmp_path / "dir.toml"), "is a directory")
    (tmp_path / "x.json").write_text("{}")
    expect(ConfigError, lambda: C.resolve(file=tmp_path / "x.json"), "use a .toml, .yaml")
    expect(ConfigError, lambda: C.load_config_file(3), "config file 3")
    expect(ConfigError, lambda: C.load_config_file(""), "config file ''")


def test_a_file_combined_with_overrides_is_checked_once_as_a_whole(tmp_path):
    # An SB3 agent from the file and its budget from the command line: valid together.
    path = tmp_path / "sb3.toml"
    path.write_text('conditions = ["A1", "dqn"]\n')
    cfg = C.resolve(file=path, overrides={"budget_steps": "1000"})
    assert cfg.conditions == ("A1", "dqn") and cfg.budget_steps == 1000


# What is accepted on purpose (documented in the config module and the changelog).
ACCEPTED = [
    ("upper.TOML", "episodes = 3\n", {"episodes": 3}),  # the suffix in any case
    ("bom.yaml", "\ufeffepisodes: 4\n", {"episodes": 4}),  # a byte-order mark
    ("int_for_float.toml", "[sarsa]\nalpha = 1\n", {"sarsa": SarsaConfig(alpha=1.0)}),
    ("conditions_string.toml", 'conditions = "A1"\n', {"conditions": ("A1",)}),  # "A0,A1"
    ("dotted.yaml", "sarsa.alpha: 0.5\n", {"sarsa": SarsaConfig(alpha=0.5)}),
    ("preset_only.toml", 'preset = "demo"\n', {"name": "demo"}),
]


@pytest.mark.parametrize(("name", "content", "want"), ACCEPTED)
def test_documented_acceptances(tmp_path, name, content, want):
    path = tmp_path / name
    path.write_text(content)
    cfg = C.resolve(file=path)
    assert {k: getattr(cfg, k) for k in want} == want
    assert isinstance(cfg.sarsa.alpha, float)  # 1 and 1.0 hash alike
    # the command line's spellings of an integer and a boolean
    cfg = C.with_overrides(QUICK, {"episodes": "1_000", "sarsa.truncation_is_terminal": "yes"})
    assert cfg.episodes == 1000 and cfg.sarsa.truncation_is_terminal is True


# ---------------------------------------------------------------------- stored config JSON
JSON_CASES = [
    ("nope", ["not JSON", "line 1"]),
    ("[]", ["top level is a list"]),
    ('{"episodes": "10"}', ["episodes='10'", "not a string"]),
    ('{"episodes": 1, "episodes": 2}', ["'episodes' is set twice"]),
    ('{"episodes": NaN}', ["episodes=nan"]),
    (b"\xff\xfe", ["not UTF-8"]),
    ('{"sarsa": 3}', ["sarsa=3", "table of fields"]),
    ('{"bogus": 1}', ["unknown field 'bogus'"]),
    ('{"sarsa": {"alpha": true}}', ["sarsa.alpha=True", "not a boolean"]),
    ("[" * 100_000, ["nested too deeply"]),  # nested beyond the recursion limit
]


@pytest.mark.parametrize(("text", "needles"), JSON_CASES)
def test_stored_config_json_is_checked(text, needles):
    expect(ConfigError, lambda: C.config_from_json(text), *needles)
    src = Path("results/results.sqlite")
    expect(StoreError, lambda: C.config_from_json(text, source=src), str(src), *needles)


def test_config_json_round_trips_every_preset():
    for cfg in C.PRESETS.values():
        assert C.config_from_json(cfg.to_json()) == cfg


# ---------------------------------------------------------------------- GNG files
def _valid_arrays(beams: int = 180) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    g = EquilibriumGNG(GNGConfig(lam=5, error_threshold=0.0), rng.uniform(0, 8000, (2, beams)))
    g.fit(rng.uniform(0, 8000, (40, beams)))
    return {  # what EquilibriumGNG.save writes
        "format": np.array("soda_bench.gng"),
        "format_version": np.array(1),
        "prototypes": g.W.copy(),
        "errors": g.E.copy(),
        "edges": g.edges(),
        "config": np.array(g.config.to_json()),
        "seed": np.array(4),
        "steps": np.array(g.t),
        "counters": np.array([g.insertions, g.deletions]),
        "meta": np.array(json.dumps({"layout": "tmaze"})),
    }


@pytest.fixture(scope="module")
def good_arrays():
    return _valid_arrays()


def _write(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    return path


def _changed(arrays, **changes):
    out = dict(arrays)
    for k, v in changes.items():
        if v is None:
            out.pop(k)
        else:
            out[k] = v
    return out


GNG_CASES = [
    # (changes to a valid file's arrays (None: remove the key), needles)
    ({"prototypes": None}, ["not a soda_bench GNG file: missing 'prototypes'"]),
    ({"errors": None}, ["missing 'errors'"]),
    ({"edges": None}, ["missing 'edges'"]),
    ({"config": None}, ["missing 'config'"]),
    ({"seed": None}, ["missing 'seed'"]),
    ({"meta": None}, ["missing 'meta'"]),
    ({"format_version": None}, ["missing 'format_version'"]),
    ({"format": None}, ["not a soda_bench GNG file", "format tag"]),
    ({"format": np.array("other.thing")}, ["not a soda_bench GNG file"]),
    ({"format_version": np.array(99)}, ["format version 99", "reads 1"]),
    ({"format_version": np.array("1")}, ["format version '1'"]),
    ({"prototypes": np.zeros((5, 179))}, ["prototypes have 179 beams, the sensor has 180"]),
    ({"prototypes": np.full((5, 180), np.nan)}, ["900 NaN or infinite values"]),
    ({"prototypes": np.zeros(180)}, ["2-D array of numbers", "(180,)"]),
    ({"prototypes": np.zeros((2, 3, 180))}, ["2-D array"]),
    ({"prototypes": np.full((5, 180), "x")}, ["2-D array of numbers", "<U1"]),
    ({"prototypes": np.zeros((5, 180), dtype=bool)}, ["2-D array of numbers", "bool"]),
    ({"prototypes": np.zeros((1, 180))}, ["2 to 20000 units"]),
    ({"prototypes": np.zeros((5, 180), dtype=complex)}, ["2-D array of numbers"]),
    ({"errors": np.zeros(3)}, ["errors have shape (3,)"]),
    ({"errors": -np.ones(5)}, ["errors must be finite and >= 0"]),
    ({"errors": np.full(5, np.inf)}, ["errors must be finite"]),
    ({"edges": np.zeros((1, 3), dtype=float)}, ["edges must be (m, 3) integer rows"]),
    ({"edges": np.zeros((2, 2), dtype=int)}, ["edges must be (m, 3)"]),
    ({"edges": np.array([[0, 99, 0]])}, ["join two different units of 0..4"]),
    ({"edges": np.array([[1, 1, 0]])}, ["join two different units"]),
    ({"edges": np.array([[-1, 1, 0]])}, ["join two different units"]),
    ({"edges": np.array([[0, 1, -3]])}, ["edge ages must be integers from 0"]),
    ({"config": np.array("{")}, ["bad GNG config", "not JSON"]),
    ({"config": np.array('{"lamda": 3}')}, ["bad GNG config", "['lamda']"]),
    ({"config": np.array('{"lam": 0}')}, ["bad GNG config", "GNG lam=0"]),
    ({"config": np.array(5)}, ["bad GNG config"]),
    ({"meta": np.array("{")}, ["bad metadata", "not JSON"]),
    ({"meta": np.array("[1, 2]")}, ["bad metadata", "not a JSON object"]),
    ({"seed": np.array(-5)}, ["seed must be an integer >= 0", "-5"]),
    ({"seed": np.array("7")}, ["seed must be an integer"]),
    ({"seed": np.array([1, 2])}, ["seed must be an integer", "[1, 2]"]),
    ({"steps": np.array(-1)}, ["steps must be an integer >= 0"]),
    ({"counters": np.array([1])}, ["counters must be 2 integers"]),
    ({"counters": np.array([1.5, 2.0])}, ["counters must be 2 integers"]),
]


@pytest.mark.parametrize(("changes", "needles"), GNG_CASES)
def test_damaged_gng_files_name_the_file_and_the_problem(tmp_path, good_arrays, changes, needles):
    arrays = _changed(good_arrays, **changes)
    if "prototypes" in changes and changes["prototypes"] is not None:
        n = len(changes["prototypes"]) if changes["prototypes"].ndim == 2 else 0
        if n >= 2 and "errors" not in changes:  # keep the rest consistent: one fault a file
            arrays["errors"] = np.zeros(n)
            arrays["edges"] = np.array([[0, 1, 0]])
    if "errors" in changes and changes["errors"] is not None and len(changes["errors"]) == 5:
        arrays["prototypes"] = good_arrays["prototypes"][:5]
        arrays["edges"] = np.array([[0, 1, 0]])
    if "edges" in changes and changes["edges"] is not None:
        arrays["prototypes"] = good_arrays["prototypes"][:5]
        arrays["errors"] = np.zeros(5)
    path = _write(tmp_path / "g.npz", arrays)
    expect(StoreError, lambda: load_gng(path), str(path), *needles)
    blob = path.read_bytes()
    expect(StoreError, lambda: load_gng_bytes(blob, source="store:gng-0.npz"), "gng-0.npz")


def test_a_valid_file_loads_and_its_sensor_is_checked(tmp_path, good_arrays):
    f = load_gng(_write(tmp_path / "g.npz", good_arrays))
    assert f.seed == 4 and f.meta == {"layout": "tmaze"} and f.gng.dim == 180
    small = _changed(good_arrays, prototypes=good_arrays["prototypes"][:, :179])
    path = _write(tmp_path / "g179.npz", small)
    assert load_gng(path, beams=None).gng.dim == 179  # a network of other inputs, on request
    expect(StoreError, lambda: load_gng(path), "prototypes have 179 beams, the sensor has 180")
    expect(ConfigError, lambda: load_gng(path, beams=0), "beams=0")


BROKEN_BYTES = [
    ("empty", lambda good: b""),
    ("text", lambda good: b"hello, not a network\n"),
    ("random", lambda good: bytes(np.random.default_rng(1).integers(0, 256, 4096, np.uint8))),
    ("truncated", lambda good: good[: len(good) // 2]),
    ("one byte short", lambda good: good[:-1]),
    ("npy", lambda good: _npy(np.zeros(3))),
    ("zip of text", lambda good: _zip({"prototypes.npy": b"garbage"})),
    ("pickled", lambda good: _npz_pickled()),
]


def _npy(a):
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _zip(members):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for k, v in members.items():
            z.writestr(k, v)
    return buf.getvalue()


def _npz_pickled():
    buf = io.BytesIO()
    np.savez(buf, format=np.array("soda_bench.gng"), prototypes=np.array([object()]))
    return buf.getvalue()


@pytest.mark.parametrize(("label", "make"), BROKEN_BYTES)
def test_garbage_bytes_are_a_store_error(tmp_path, good_arrays, label, make):
    good = _write(tmp_path / "good.npz", good_arrays).read_bytes()
    path = tmp_path / "g.npz"
    path.write_bytes(make(good))
    expect(StoreError, lambda: load_gng(path), str(path), "GNG file")


def test_gng_paths_that_are_no_file(tmp_path):
    expect(StoreError, lambda: load_gng(tmp_path / "missing.npz"), "does not exist", "gng train")
    expect(StoreError, lambda: load_gng(tmp_path), "is a directory")
    expect(StoreError, lambda: load_gng_bytes("text", source="x"), "not bytes")


def test_gng_show_checks_the_file_and_the_plot(tmp_path, good_arrays):
    small = _changed(good_arrays, prototypes=good_arrays["prototypes"][:, :179])
    path = _write(tmp_path / "g179.npz", small)
    expect(StoreError, lambda: gng_train.show(path), "179 beams, the sensor has 180")
    good = _write(tmp_path / "g.npz", good_arrays)
    expect(ConfigError, lambda: gng_train.show(good, plot=tmp_path / "p.txt"), "'.png'")
    (tmp_path / "dir.png").mkdir()
    expect(StoreError, lambda: gng_train.show(good, plot=tmp_path / "dir.png"), "is a directory")
    # free-form metadata that is malformed is left out of the summary, not a crash
    odd = _write(tmp_path / "odd.npz", _changed(good_arrays, meta=np.array('{"walk": 3}')))
    assert "metadata is incomplete" in gng_train.show(odd)


def test_gng_save_is_atomic_and_checks_its_arguments(tmp_path):
    g = EquilibriumGNG(GNGConfig(), np.repeat([[0.0], [1.0]], 180, axis=1))
    path = g.save(tmp_path / "no_suffix", seed=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["no_suffix"]  # no ".npz" added
    assert load_gng(path).seed == 1
    expect(ConfigError, lambda: g.save(tmp_path / "x.npz", seed=-1), "seed=-1")
    expect(ConfigError, lambda: g.save(tmp_path / "x.npz", meta=[1]), "meta=[1]")
    (tmp_path / "file").write_text("")
    expect(StoreError, lambda: g.save(tmp_path / "file" / "g.npz"), "cannot be written")


def test_feature_maps_refuse_bad_prototypes():
    expect(ConfigError, lambda: FeatureMap(np.zeros((3, 179)), beams=180), "179 beams")
    expect(ConfigError, lambda: FeatureMap([["a"]]), "array of numbers")
    expect(ConfigError, lambda: FeatureMap(np.full((2, 3), np.nan)), "NaN or infinite")
    expect(ConfigError, lambda: FeatureMap(np.zeros((0, 3))), "(n, D)")
    expect(ConfigError, lambda: FeatureMap(np.zeros((2, 3)), z=math.inf), "z=inf")
    expect(ConfigError, lambda: FeatureMap(np.zeros((2, 3)), z=0), "z=0")


# ---------------------------------------------------------------------- GNG training inputs
def test_gng_training_checks_everything_before_the_walk(tmp_path):
    ragged = tmp_path / "ragged.txt"
    ragged.write_text(RAGGED)
    expect(
        ConfigError,
        lambda: gng_train.train_feature_map(layout=str(ragged), steps=10, progress=False),
        f"layout={str(ragged)!r}",
        f"{ragged} line 5: ragged row",
    )
    binary = tmp_path / "binary.txt"
    binary.write_bytes(b"\xff\xfe\x00grid")
    expect(
        ConfigError,
        lambda: gng_train.train_feature_map(layout=str(binary), steps=10, progress=False),
        str(binary),
        "not a UTF-8 text file",
    )
    kw = {"steps": 10, "progress": False}
    expect(ConfigError, lambda: gng_train.train_feature_map(config="big", **kw), "'big'")
    expect(ConfigError, lambda: gng_train.train_feature_map(seed=-1, **kw), "seed=-1")
    expect(ConfigError, lambda: gng_train.train_feature_map(steps=0), "steps=0")
    expect(StoreError, lambda: gng_train.train_feature_map(out=tmp_path, **kw), "directory")
    expect(ConfigError, lambda: gng_train.train_feature_map(lam=0, **kw), "GNG lam=0")
    expect(ConfigError, lambda: gng_train.calibrate([], [0]), "at least one threshold")
    expect(ConfigError, lambda: gng_train.calibrate([math.nan], [0]), "threshold=nan")
    expect(ConfigError, lambda: gng_train.calibrate([1.0], [-1]), "seed=-1")
    expect(ConfigError, lambda: gng_train.calibrate([1.0], [0], workers=0), "workers=0")
    expect(ConfigError, lambda: gng_train.calibrate("1e9", [0]), "thresholds='1e9'")
    expect(ConfigError, lambda: gng_train.quantization_sample("tmaze", 0), "n=0")


def test_single_runs_check_everything_before_the_first_episode(tmp_path, good_arrays):
    gng = _write(tmp_path / "g.npz", good_arrays)  # trained in "tmaze"
    kw = {"gng": gng, "out": tmp_path / "run", "progress": False}
    expect(ConfigError, lambda: train_agent(condition="A1", episodes=0, **kw), "episodes=0")
    expect(ConfigError, lambda: train_agent(condition="A3", episodes=1, **kw), "'A3'")
    expect(ConfigError, lambda: train_agent(condition="A1", episodes=1, layout="x", **kw), "'x'")
    expect(
        ConfigError,
        lambda: train_agent(condition="A1", episodes=1, layout="corridor", **kw),
        "trained in layout 'tmaze', not 'corridor'",
    )
    missing = {**kw, "gng": tmp_path / "none.npz"}
    expect(StoreError, lambda: train_agent(condition="A1", episodes=1, **missing), "none.npz")
    (tmp_path / "afile").write_text("")
    blocked = {**kw, "out": tmp_path / "afile"}
    expect(StoreError, lambda: train_agent(condition="A1", episodes=1, **blocked), "is a file")
    assert not (tmp_path / "run" / "episodes.csv").exists()


# ---------------------------------------------------------------------- agent checkpoints
@pytest.fixture
def agent():
    features = FeatureMap(np.array([[0.0, 0.0], [5000.0, 0.0], [10000.0, 0.0]]))
    return SodaAgent(LineWorld(), features, condition="A0", seed=1, compiled=False)


def _state(agent, **changes):
    state = agent.state_dict()
    for k, v in changes.items():
        if v is None:
            state.pop(k)
        else:
            state[k] = v
    return state


CHECKPOINT_CASES = [
    ({"Q": None}, ["keys", "another soda_bench version"]),
    ({"bogus": 1}, ["keys", "bogus"]),
    ({"Q": np.zeros((2, 4))}, ["checkpoint Q is float64 (2, 4)", "(3, 4)", "another GNG"]),
    ({"Q": np.zeros((3, 4), dtype=np.int64)}, ["checkpoint Q is int64"]),
    ({"Q": [[0.0] * 4] * 3}, ["checkpoint Q is list"]),
    ({"Q": np.full((3, 4), np.nan)}, ["12 NaN/inf"]),
    ({"rng": {"key": 1}}, ["tie-breaking RNG state", "'counter': int"]),
    ({"rng": {"key": -1, "counter": 0}}, ["tie-breaking RNG state", "2**64"]),
    ({"rng": {"key": 1.5, "counter": 0}}, ["tie-breaking RNG state"]),
    ({"rng": {"key": True, "counter": 0}}, ["tie-breaking RNG state"]),
    ({"rng": [1, 2]}, ["tie-breaking RNG state"]),
    ({"episodes_done": -1}, ["checkpoint episodes_done=-1"]),
    ({"episodes_done": 1.5}, ["checkpoint episodes_done=1.5"]),
    ({"episodes_done": True}, ["checkpoint episodes_done=True"]),
    ({"steps_done": "3"}, ["checkpoint steps_done='3'"]),
]


@pytest.mark.parametrize(("changes", "needles"), CHECKPOINT_CASES)
def test_damaged_checkpoints_are_refused_and_change_nothing(agent, changes, needles):
    agent.run_episode()
    before = agent.state_dict()
    expect(ConfigError, lambda: agent.load_state_dict(_state(agent, **changes)), *needles)
    after = agent.state_dict()
    assert np.array_equal(before["Q"], after["Q"]) and before["rng"] == after["rng"]
    assert before["episodes_done"] == after["episodes_done"]


def test_a_checkpoint_round_trips(agent):
    agent.run_episode()
    state = agent.state_dict()
    other = SodaAgent(LineWorld(), agent.features, condition="A0", seed=1, compiled=False)
    other.load_state_dict(state)
    assert other.state_dict()["rng"] == state["rng"] and other.episodes_done == 1
    expect(ConfigError, lambda: other.load_state_dict([1]), "not a dict")


def test_agents_refuse_bad_arguments():
    f = FeatureMap(np.array([[0.0, 0.0], [1.0, 0.0]]))
    expect(ConfigError, lambda: SodaAgent(LineWorld(), f, condition="A3"), "'A3'")
    expect(ConfigError, lambda: SodaAgent(LineWorld(), f, seed=-1), "seed=-1")
    expect(ConfigError, lambda: SodaAgent(LineWorld(), np.zeros((2, 2))), "FeatureMap")
    expect(ConfigError, lambda: SodaAgent(LineWorld(), f, sarsa={"alpha": 1}), "SarsaConfig")
    expect(ConfigError, lambda: SodaAgent(LineWorld(), f, compiled="yes"), "compiled='yes'")


# ---------------------------------------------------------------------- SB3 agents
def test_sb3_agent_names_and_arguments():
    expect(ConfigError, lambda: zoo.hyperparams("td3", "soda_bench/TMaze-v0"), "'td3'", "dqn")
    expect(ConfigError, lambda: zoo.check_agent(None), "None", "ppo")
    kw = {"layout": "tmaze", "seed": 0, "budget_steps": 10, "max_episode_steps": 10}
    expect(ConfigError, lambda: sb3.train_sb3("td3", **kw), "'td3'")
    expect(ConfigError, lambda: sb3.train_sb3("dqn", **{**kw, "seed": -1}), "seed=-1")
    expect(ConfigError, lambda: sb3.train_sb3("dqn", **{**kw, "seed": 2**33}), "32-bit")
    expect(ConfigError, lambda: sb3.train_sb3("dqn", **{**kw, "budget_steps": 0}), "budget")
    expect(ConfigError, lambda: sb3.train_sb3("dqn", **{**kw, "layout": "x"}), "layout='x'")
    expect(ConfigError, lambda: sb3.train_sb3("dqn-options", **kw), "needs a GNG")


class FakeDQN:
    def __init__(self, policy, env, learning_rate=1e-3, gamma=0.99, seed=None, device="auto"):
        pass


def test_sb3_hyperparameter_names_are_checked_against_the_algorithm():
    zoo.check_hyperparams("dqn", {"learning_rate": 1e-3, "gamma": 0.9}, FakeDQN)
    expect(
        ConfigError,
        lambda: zoo.check_hyperparams("dqn", {"learning_rte": 1e-3}, FakeDQN),
        "dqn.yml",
        "['learning_rte']",
        "learning_rate",
    )


HYPERPARAM_FILES = [
    ("soda_bench/TMaze-v0:\n  policy: [1\n", ["not valid YAML"]),
    ("soda_bench/TMaze-v0: {policy: MlpPolicy}\nsoda_bench/TMaze-v0: {}\n", ["set twice"]),
    ("- 1\n", ["top level must be a mapping"]),
    ("other/Env-v0: {policy: MlpPolicy}\n", ["no entry 'soda_bench/TMaze-v0'", "other/Env-v0"]),
    ("soda_bench/TMaze-v0: 3\n", ["entry 'soda_bench/TMaze-v0' must be a mapping"]),
    ("soda_bench/TMaze-v0: {policy: 3}\n", ["policy=3"]),
    ("soda_bench/TMaze-v0: {n_envs: 0}\n", ["n_envs=0", "integer from 1"]),
    ("soda_bench/TMaze-v0: {n_envs: true}\n", ["n_envs=True"]),
]


@pytest.mark.parametrize(("content", "needles"), HYPERPARAM_FILES)
def test_hyperparameter_files_are_checked(tmp_path, monkeypatch, content, needles):
    (tmp_path / "dqn.yml").write_text(content)
    monkeypatch.setattr(zoo, "baselines_dir", lambda: tmp_path)
    expect(ConfigError, lambda: zoo.hyperparams("dqn", "soda_bench/TMaze-v0"), *needles)


def test_a_binary_hyperparameter_file(tmp_path, monkeypatch):
    (tmp_path / "dqn.yml").write_bytes(b"\xff\xfe\xfd")
    monkeypatch.setattr(zoo, "baselines_dir", lambda: tmp_path)
    expect(ConfigError, lambda: zoo.hyperparams("dqn", "x"), "dqn.yml", "not a UTF-8 text file")


# ---------------------------------------------------------------------- bench, verify, stats
BENCH_CASES = [
    ({"sections": ("gpu",)}, ["unknown bench sections ['gpu']", "'env'"]),
    ({"sections": ()}, ["sections=()", "give some of"]),
    ({"sections": "env"}, ["sections='env'", "a list"]),
    ({"steps": 0}, ["steps=0", "integer from 1"]),
    ({"rounds": True}, ["rounds=True"]),
    ({"rounds": 10**6}, ["rounds=1000000", "to 1000"]),
    ({"agent_steps": 1.5}, ["agent_steps=1.5"]),
    ({"gng_steps": -1}, ["gng_steps=-1"]),
    ({"vector_sizes": (0,)}, ["vector size=0"]),
    ({"vector_sizes": "16"}, ["vector_sizes='16'"]),
    ({"sections": ("vector",), "vector_sizes": ()}, ["vector_sizes=()"]),
    ({"layout": "nowhere"}, ["layout='nowhere'", "not a shipped layout"]),
    ({"seed": -1}, ["seed=-1"]),
]


@pytest.mark.parametrize(("kwargs", "needles"), BENCH_CASES)
def test_bench_arguments_are_checked_before_anything_is_timed(kwargs, needles):
    kwargs = dict(kwargs)
    sections = kwargs.pop("sections", ("env",))
    expect(ConfigError, lambda: bench(sections, **kwargs), *needles)


VERIFY_CASES = [
    (lambda: verify.compare_casters(-1, ["tmaze"], 0), ["n_poses=-1"]),
    (lambda: verify.compare_casters(10, "tmaze", 0), ["layouts='tmaze'", "a list"]),
    (lambda: verify.compare_casters(10, [], 0), ["at least one layout"]),
    (lambda: verify.compare_casters(10, ["tmaze"], -1), ["seed=-1"]),
    (lambda: verify.compare_casters(10, ["tmaze"], 0, tol=math.nan), ["tol=nan"]),
    (lambda: verify.compare_casters(10, ["nowhere"], 0), ["layout='nowhere'"]),
    (lambda: verify.compare_casters(10, ["tmaze"], 0, collision_poses=1.5), ["collision_poses"]),
    (lambda: verify.compare_walks(["tmaze"], -5, 0), ["n_steps=-5"]),
    (lambda: verify.compare_walks([RAGGED], 5, 0), ["ragged row"]),
    (lambda: verify.random_layouts(-1, 0), ["n=-1"]),
]


@pytest.mark.parametrize(("call", "needles"), VERIFY_CASES)
def test_verify_arguments_are_checked(call, needles):
    expect(ConfigError, call, *needles)


@pytest.mark.parametrize(
    "argv", [["--poses", "x"], ["--poses", "-3"], ["--tol", "nan"], ["--layouts", "nowhere"]]
)
def test_verify_command_line_errors_are_one_line(argv, capsys):
    with pytest.raises(SystemExit) as info:
        verify.main([*argv, "--poses", "4"] if argv[0] != "--poses" else argv)
    assert info.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("python -m soda_bench.measure.verify: error:")
    assert "not allowed" in last or "not an integer" in last


STATS_CASES = [
    (lambda: stats.iqm([]), ["no scores"]),
    (lambda: stats.iqm([1.0, math.nan]), ["1 scores are NaN"]),
    (lambda: stats.iqm("abc"), ["must be numbers"]),
    (lambda: stats.bootstrap_ci([1.0], reps=0), ["reps=0"]),
    (lambda: stats.bootstrap_ci([1.0], confidence=1.0), ["confidence=1.0", "(0, 1)"]),
    (lambda: stats.bootstrap_ci([1.0], seed=-1), ["seed=-1"]),
    (lambda: stats.probability_of_improvement([], [1.0]), ["first agent", "no scores"]),
    (lambda: stats.probability_of_improvement_ci([1.0], [math.inf]), ["second agent"]),
    (lambda: stats.performance_profile([1.0], [math.nan]), ["thresholds"]),
]


@pytest.mark.parametrize(("call", "needles"), STATS_CASES)
def test_statistics_refuse_empty_or_non_finite_scores(call, needles):
    expect(ConfigError, call, *needles)


def test_projection_arguments(tmp_path):
    expect(ConfigError, lambda: project(tmp_path, QUICK, workers=(0,)), "workers=0")
    expect(ConfigError, lambda: project(tmp_path, QUICK, workers=()), "workers=()")
    expect(ConfigError, lambda: project(3, QUICK), "results=3")
    expect(ConfigError, lambda: project(tmp_path, "paper"), "target='paper'")
    expect(ConfigError, lambda: project(tmp_path, QUICK), "no results store")


# ---------------------------------------------------------------------- atomic artifacts
def test_atomic_writes_leave_the_old_file_or_the_new_one(tmp_path):
    import os

    from soda_bench import atomic

    path = tmp_path / "a.json"
    atomic.write_text(path, "old")

    def half(tmp):
        tmp.write_text("ne")
        raise OSError("disk full")

    expect(StoreError, lambda: atomic.write_with(path, half), str(path), "disk full")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.json"]
    atomic.write_bytes(path, b"new")
    assert path.read_bytes() == b"new"
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's owner-only 0o600
    (tmp_path / "f").write_text("")
    expect(StoreError, lambda: atomic.write_text(tmp_path / "f" / "x", "x"), "cannot be written")


# ---------------------------------------------------------------------- generated inputs
FIELDS = [
    "n_gngs",
    "gng_steps",
    "runs_per_gng",
    "episodes",
    "seed",
    "workers",
    "video_frames",
    "budget_steps",
    "conditions",
    "gng_config",
    "backend",
    "name",
    "layout",
    "sarsa.alpha",
    "sarsa.q_init",
    "sarsa.truncation_is_terminal",
    "options.tf_max_steps",
    "options.initial_hill_climb",
]
VALUES = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.none(),
    st.text(max_size=12),
    st.sampled_from(["A0", "A1,A0", "dqn", "tmaze", "1e3", "0.5", "true", "nan", "local"]),
    st.lists(st.sampled_from(["A0", "A1", "ppo", 3]), max_size=3),
)
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(st.dictionaries(st.sampled_from(FIELDS), VALUES, max_size=4), st.booleans())
def test_generated_overrides_are_accepted_valid_or_refused_in_one_line(data, typed):
    # text=True: --set values (strings parsed); typed: a file's or stored JSON's values
    try:
        if typed:
            cfg = C.config_from_json(json.dumps(data))
        else:
            cfg = C.with_overrides(QUICK, {k: str(v) for k, v in data.items()})
    except (ConfigError, StoreError) as err:
        assert "\n" not in str(err)
        return
    # accepted: a valid config, which survives its own JSON
    assert C.config_from_json(cfg.to_json()) == cfg


@FAST
@given(st.binary(max_size=200), st.sampled_from([".toml", ".yaml"]))
def test_generated_config_files_never_escape_as_other_errors(tmp_path_factory, data, suffix):
    path = tmp_path_factory.mktemp("cfg") / f"exp{suffix}"
    path.write_bytes(data)
    try:
        C.resolve(file=path)
    except ConfigError as err:
        assert "\n" not in str(err) and str(path) in str(err)


GNG_KEYS = ["prototypes", "errors", "edges", "seed", "steps", "counters", "format_version"]
ARRAYS = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.int64, np.uint8, np.bool_, np.float32]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6),
)


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.dictionaries(st.sampled_from(GNG_KEYS), st.one_of(st.none(), ARRAYS), max_size=3))
def test_generated_gng_files_are_loaded_valid_or_refused(good_arrays, changes):
    arrays = _changed(good_arrays, **changes)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    try:
        f = load_gng_bytes(buf.getvalue(), source="gen.npz", beams=None)
    except StoreError as err:
        assert "\n" not in str(err) and str(err).startswith("gen.npz: ")
        return
    W = f.gng.W
    assert W.ndim == 2 and len(W) >= 2 and np.isfinite(W).all() and (f.gng.E >= 0).all()


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.integers(min_value=0), st.integers(min_value=0, max_value=255), st.booleans())
def test_flipped_or_cut_gng_bytes_are_refused_or_still_whole(good_arrays, pos, byte, cut):
    buf = io.BytesIO()
    np.savez(buf, **good_arrays)
    data = bytearray(buf.getvalue())
    pos %= len(data)
    if cut:
        data = data[:pos]
    else:
        data[pos] = byte
    try:
        f = load_gng_bytes(bytes(data), source="flip.npz")
    except StoreError as err:
        assert "\n" not in str(err)
        return
    assert f.gng.dim == 180 and np.isfinite(f.gng.W).all()
