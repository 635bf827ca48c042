"""Property-based tests (hypothesis): generated task files, option sets, YAML texts and sweep task lists, valid
and invalid, each checked against the contract of the command line:

- exit status 0 or 2, never 1 (an internal error is a bug whatever the input);
- status 2: exactly one stderr line "drakevs: error: ...", of bounded length, and no file left in the output;
- status 0: a result.json whose numbers are finite (or null) and whose status is one of the statuses;
- the loaders (task files, sweep task lists) return or raise BadInput in one line, never anything else.

Examples per CI run: EXAMPLES below, 530 in all (derandomised, so a CI run is reproducible).
DRAKEVS_HYPOTHESIS_SCALE=10 multiplies them, DRAKEVS_HYPOTHESIS_RANDOM=1 draws new ones each run, for a hunt.
"""
import json
import math
import os
import string

import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from drakevs.cli import main  # noqa: E402
from drakevs.core.law import METHODS  # noqa: E402
from drakevs.errors import BadInput  # noqa: E402
from drakevs.core.status import STATUSES  # noqa: E402

SCALE = int(os.environ.get("DRAKEVS_HYPOTHESIS_SCALE", "1"))
EXAMPLES = {"task_files": 40 * SCALE, "options": 40 * SCALE, "yaml_fuzz": 300 * SCALE, "task_lists": 150 * SCALE}


def _settings(name):
    return settings(max_examples=EXAMPLES[name], deadline=None, database=None,
                    derandomize=os.environ.get("DRAKEVS_HYPOTHESIS_RANDOM") != "1",
                    suppress_health_check=list(HealthCheck))


# ---------------------------------------------------------------- values, good and bad

weird_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, 5e-324, 1.7976931348623157e308, 1e-9, 1e9]),
    st.integers(min_value=-(2**80), max_value=2**80),
)
yaml_scalars = st.one_of(st.none(), st.booleans(), weird_floats, st.text(max_size=20),
                         st.sampled_from(["1e3", "nan", ".inf", "~", "yes", "0x10"]))
yaml_values = st.recursive(yaml_scalars, lambda inner: st.one_of(st.lists(inner, max_size=7),
                                                                 st.dictionaries(st.text(max_size=8), inner,
                                                                                 max_size=4)), max_leaves=20)


def _near(value, spread):
    return st.floats(min_value=value - spread, max_value=value + spread, allow_nan=False)


def _row(base, spread):
    return st.tuples(*[_near(b, spread) for b in base]).map(list)


good_initial = _row([0.0, -1.7, 0.0, 0.0, 0.0, -1.57], 0.1)
good_desired = _row([0.0, -1.5, 0.0, 0.0, 0.0, -1.57], 0.1)
good_points = st.lists(st.tuples(st.floats(-0.25, 0.25), st.floats(-0.25, 0.25), st.floats(-0.1, 0.1)).map(list),
                       min_size=4, max_size=8)

good_run = st.fixed_dictionaries({}, optional={
    "method": st.sampled_from(list(METHODS)),
    "gain": st.floats(min_value=0.01, max_value=5.0),
    "duration": st.sampled_from([0.04, 0.06, 0.1]),
    "period": st.sampled_from([0.01, 0.02]),
    "interaction": st.sampled_from(["current", "desired", "mean"]),
    "reference_point": st.integers(min_value=0, max_value=3),
    "weights": st.fixed_dictionaries({}, optional={"sigma_d": st.floats(1.0, 100.0), "margin_u": st.floats(0, 100),
                                                   "rho": st.floats(0.0, 0.45)}),
    "estimation": st.fixed_dictionaries({}, optional={"depth_scale": st.floats(min_value=0.5, max_value=2.0),
                                                      "focal_scale": st.floats(min_value=0.5, max_value=2.0)}),
    "faults": st.fixed_dictionaries({}, optional={
        "pixel_noise_px": st.floats(min_value=0.0, max_value=3.0),
        "latency_steps": st.integers(min_value=0, max_value=3),
        "occlusions": st.lists(st.tuples(st.integers(0, 3), st.just(0.0), st.floats(0.01, 1.0)).map(list),
                               max_size=2),
        "nan_from_s": st.sampled_from([0.0, 0.02, 0.04])}),
})
good_task = st.fixed_dictionaries(
    {"initial_camera": good_initial, "desired_camera": good_desired},
    optional={"name": st.text(alphabet=string.ascii_letters, min_size=1, max_size=10),
              "scale": st.floats(min_value=0.1, max_value=3.0),
              "intrinsics": st.fixed_dictionaries({}, optional={"fx": st.floats(min_value=800, max_value=1200),
                                                                "width": st.integers(min_value=600, max_value=1280)}),
              "object_points": good_points,
              "run": good_run})


@st.composite
def task_files(draw):
    """A valid-looking task (half of them), or one with a field (maybe a nested one) replaced by any YAML value."""
    spec = draw(good_task)
    if draw(st.booleans()):
        node, keys = spec, []
        while isinstance(node, dict) and node and draw(st.booleans()):
            key = draw(st.sampled_from(sorted(node)))
            keys.append(key)
            if not isinstance(node[key], dict):
                break
            node = node[key]
        target = spec
        for key in keys[:-1]:
            target = target[key]
        key = keys[-1] if keys else draw(st.sampled_from(["initial_camera", "desired_camera", "scale", "extra"]))
        target[key] = draw(yaml_values)
    return spec


# ---------------------------------------------------------------- the contract

def _files(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def _check_contract(code, captured, out):
    assert code in (0, 2), f"exit {code}: {captured.err[-1500:]}"
    event(f"exit {code}")
    if code == 2:
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("drakevs: error: "), captured.err[-1500:]
        assert len(lines[0]) < 800
        assert not out.exists() or _files(out) == []
        return None
    result = json.loads((out / "result.json").read_text())
    event(f"status {result['status']}")
    assert result["status"] in STATUSES
    numbers = [v for v in result["metrics"].values() if isinstance(v, float)]
    assert all(math.isfinite(v) for v in numbers)
    return result


@_settings("task_files")
@given(spec=task_files())
def test_generated_task_files_keep_the_contract(tmp_path_factory, spec):
    root = tmp_path_factory.mktemp("taskfile")
    path = root / "task.yaml"
    path.write_text(yaml.safe_dump(spec, allow_unicode=True))
    out = root / "out"
    code, captured = _run_captured(["run", "--task", str(path), "--out", str(out), "--duration", "0.06"])
    _check_contract(code, captured, out)


options = st.lists(st.one_of(
    st.tuples(st.just("--method"), st.one_of(st.sampled_from(list(METHODS)), st.text(max_size=30))),
    st.tuples(st.just("--gain"), st.one_of(st.sampled_from(["0.5", "2", "nan", "inf", "-1", "0", "1e400", "x"]),
                                           st.floats().map(repr))),
    st.tuples(st.just("--period"), st.sampled_from(["0.02", "0.01", "1e-9", "0", "-1", "0.5"])),
    st.tuples(st.just("--latency"), st.one_of(st.integers(-2, 4).map(str), st.just(str(2**70)))),
    st.tuples(st.just("--occlude"), st.one_of(
        st.tuples(st.integers(-1, 8), st.floats(-1, 1), st.floats(-1, 1)).map(lambda t: "%d:%r:%r" % t),
        st.text(alphabet="0123456789:.-e", max_size=10))),
    st.tuples(st.just("--hand-eye"), st.lists(weird_floats.map(repr), min_size=5, max_size=7).map(",".join)),
    st.tuples(st.just("--depth-scale"), st.sampled_from(["1.2", "0.8", "0", "1e-300", "1e300", "nan"])),
    st.tuples(st.just("--focal-scale"), st.sampled_from(["1.1", "0.9", "0", "1e-300", "1e300"])),
    st.tuples(st.just("--principal-offset"), st.sampled_from(["5,-3", "1e300,0", "nan,1", "1", "a,b"])),
    st.tuples(st.just("--pixel-noise"), st.sampled_from(["0.5", "-1", "1e300", "inf"])),
    st.tuples(st.just("--nan-from"), st.sampled_from(["0", "0.04", "-1", "nan"])),
    st.tuples(st.just("--seed"), st.sampled_from(["0", "7", "-1", str(2**64)])),
    st.tuples(st.just("--interaction"), st.sampled_from(["current", "desired", "mean", "median"])),
    st.tuples(st.just("--robot"), st.sampled_from(["free", "ur5", ""])),
    st.tuples(st.just("--reference-point"), st.sampled_from(["0", "5", "6", "-1"])),
    st.tuples(st.just("--max-control-steps"), st.sampled_from(["1", "3", "1000", "0"])),
), max_size=5)


@_settings("options")
@given(opts=options, duration=st.sampled_from(["0.04", "0.1", "1e9", "0", "-1"]))
def test_generated_option_sets_keep_the_contract(tmp_path_factory, opts, duration):
    root = tmp_path_factory.mktemp("options")
    out = root / "out"
    argv = ["run", "--out", str(out), "--duration", duration] + [x for pair in opts for x in pair]
    code, captured = _run_captured(argv)
    _check_contract(code, captured, out)


# ---------------------------------------------------------------- the loaders, fuzzed

VALID_TEXT = ("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
              "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n"
              "intrinsics: {fx: 1000.0, width: 640}\n"
              "run:\n  method: hybrid\n  weights: {sigma_d: 30.0}\n  faults: {occlusions: [[1, 0.5, 1.0]]}\n")
YAML_ALPHABET = string.ascii_letters + string.digits + " :-[]{},.#&*!|>'\"\n\t%@`?~" + "\u00e9\u0000\ufeff"


@st.composite
def mutated_yaml(draw):
    text = VALID_TEXT
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 6)))
        text = text[:i] + draw(st.text(alphabet=YAML_ALPHABET, max_size=6)) + text[j:]
    return text


@_settings("yaml_fuzz")
@given(text=st.one_of(mutated_yaml(), st.text(alphabet=YAML_ALPHABET, max_size=80),
                      st.binary(max_size=40).map(lambda b: b.decode("latin-1"))))
def test_the_task_file_loader_returns_or_says_what_is_wrong_in_one_line(tmp_path_factory, text):
    from drakevs.scenarios.files import load_run_file
    path = tmp_path_factory.mktemp("fuzz") / "task.yaml"
    path.write_bytes(text.encode("utf-8", errors="surrogatepass"))
    try:
        task, overrides = load_run_file(path)
    except BadInput as err:
        assert "\n" not in str(err) and str(err).startswith(f"task file {path}") and len(str(err)) < 800
    else:
        assert task.n_points >= 4 and isinstance(overrides, dict)


ENTRIES = st.one_of(st.sampled_from(["seed1", "seed2", "rotz-30", "general", "random:2:3", "random:-1", "random:x",
                                     "canonical", "a.yaml", "b.yaml", "c.yaml", "task.yaml", "missing.yaml", ""]),
                    st.text(max_size=12), st.integers(), st.none(), st.lists(st.just("seed1"), max_size=2))


@_settings("task_lists")
@given(lists=st.dictionaries(st.sampled_from(["a.yaml", "b.yaml", "c.yaml"]),
                             st.one_of(st.fixed_dictionaries({"tasks": st.lists(ENTRIES, max_size=4)}),
                                       st.fixed_dictionaries({"tasks": ENTRIES}), yaml_values),
                             min_size=1, max_size=3),
       raw=st.one_of(st.none(), mutated_yaml()))
def test_sweep_task_lists_return_distinct_tasks_or_say_what_is_wrong(tmp_path_factory, lists, raw):
    from drakevs.scenarios.benchmarks import get_task_set
    root = tmp_path_factory.mktemp("lists")
    (root / "task.yaml").write_text(VALID_TEXT if raw is None else raw)
    for name, content in lists.items():
        (root / name).write_text(yaml.safe_dump(content))
    first = root / next(iter(lists))
    try:
        tasks = get_task_set(str(first))
    except BadInput as err:
        assert "\n" not in str(err) and len(str(err)) < 800
    else:
        names = [t.name for t in tasks]
        assert names and len(set(names)) == len(names)


# ---------------------------------------------------------------- helpers

class _Captured:
    def __init__(self, out, err):
        self.out, self.err = out, err


def _run_captured(argv):
    import contextlib
    import io
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, _Captured(out.getvalue(), err.getvalue())
