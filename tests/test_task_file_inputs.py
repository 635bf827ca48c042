"""Task files (probe 3, H1-H5): YAML merge keys, .inf twist bounds, task names, list entries with commas, and the
"task file ...: run.FIELD" prefix of the run section's point indices."""
import pytest

from drakevs.errors import BadInput
from drakevs.scenarios.benchmarks import get_task_set
from drakevs.scenarios.files import load_run_file, read_yaml

ROWS = ("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
        "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n")


def _task_file(tmp_path, text, name="task.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# --- H1: merge keys are YAML; the mapping's own keys override the merged ones; own duplicates are still refused.

def test_a_merge_key_brings_in_a_template(tmp_path):
    path = _task_file(tmp_path, "_run: &run {method: ibvs, gain: 0.7}\n" + ROWS
                      + "run:\n  <<: *run\n  duration: 0.3\n")
    assert load_run_file(path)[1] == {"method": "ibvs", "gain": 0.7, "duration": 0.3}


def test_own_keys_override_merged_ones_and_a_list_of_templates_merges_in_order(tmp_path):
    path = _task_file(tmp_path, "_a: &a {method: ibvs, gain: 0.7}\n_b: &b {gain: 0.9, period: 0.04}\n" + ROWS
                      + "run:\n  <<: [*a, *b]\n  gain: 0.3\n")
    assert load_run_file(path)[1] == {"method": "ibvs", "gain": 0.3, "period": 0.04}


@pytest.mark.parametrize("text", ["a: 1\nb: 2\na: 3\n", "_t: &t {x: 1}\nm:\n  <<: *t\n  y: 1\n  y: 2\n"])
def test_a_duplicate_of_a_mappings_own_key_is_still_refused(tmp_path, text):
    with pytest.raises(BadInput, match="duplicate key"):
        read_yaml(_task_file(tmp_path, text))


# --- H2: .inf is "no bound" for the twist bounds, as the docstring says; other non-finite values are refused.

@pytest.mark.parametrize("name", ["max_linear_speed", "max_angular_speed"])
def test_inf_twist_bound_is_no_bound(tmp_path, name):
    path = _task_file(tmp_path, ROWS + f"run: {{method: qp, constraints: {{{name}: .inf}}}}\n")
    assert getattr(load_run_file(path)[1]["constraints"], name) == float("inf")


@pytest.mark.parametrize("name, value", [(n, v) for n in ("max_linear_speed", "max_angular_speed")
                                         for v in ("-.inf", ".nan", "0", "-1.0")]
                         + [(n, ".inf") for n in ("margin_px", "visibility_rate", "joint_margin_rad",
                                                  "joint_rate", "slack_penalty")])
def test_other_non_finite_or_non_positive_constraint_values_are_refused(tmp_path, name, value):
    path = _task_file(tmp_path, ROWS + f"run: {{constraints: {{{name}: {value}}}}}\n")
    with pytest.raises(BadInput, match=rf"task file .*run.constraints.*{name}"):
        load_run_file(path)


# --- H3: names that would break one-line summaries and CSV rows.

BAD_NAMES = ['"a\\nb"', '"a\\u0000b"', '"a\\tb"', '"a\\rb"', '"a\\u2028b"', '"a\\u2029b"', '"a\\u0085b"',
             '"a\\u001bb"', '"   "', '"\\t"', '"."', '".."']


@pytest.mark.parametrize("name", BAD_NAMES)
def test_a_bad_task_name_is_refused(tmp_path, name):
    path = _task_file(tmp_path, ROWS + f"name: {name}\n")
    with pytest.raises(BadInput, match=r"task file .*name") as info:
        load_run_file(path)
    assert "\n" not in str(info.value) and "\u2028" not in str(info.value)


@pytest.mark.parametrize("name", ['"🚀ü"', '"x,\\"y\\""', '"a b"', '"a/b"', '"...x"'])
def test_unusual_but_printable_names_are_taken(tmp_path, name):
    load_run_file(_task_file(tmp_path, ROWS + f"name: {name}\n"))


def test_the_api_refuses_a_bad_task_name_too():
    from drakevs.scenarios.tasks import task_from_rows
    with pytest.raises(BadInput, match="name"):
        task_from_rows("a\nb", (0.0, -1.7, 0.0, 0.0, 0.0, -1.57), (0.0, -1.5, 0.0, 0.0, 0.0, -1.57))


# --- H4: a task set that is as a whole an existing file is that file, commas and all.

def test_a_list_entry_with_a_comma_is_one_path(tmp_path):
    (tmp_path / "a,b").mkdir()
    _task_file(tmp_path / "a,b", ROWS, "c.yaml")
    listing = _task_file(tmp_path, 'tasks: ["a,b/c.yaml"]\n', "list.yaml")
    assert [t.name for t in get_task_set(str(listing))] == ["c"]
    assert [t.name for t in get_task_set(str(tmp_path / "a,b" / "c.yaml"))] == ["c"]


def test_sets_joined_by_commas_are_still_split(tmp_path):
    path = _task_file(tmp_path, ROWS, "one.yaml")
    assert [t.name for t in get_task_set(f"seed1,{path}")] == ["seed1", "one"]


# --- H5: the run section's point indices are checked against the file's task, with the file's prefix.

@pytest.mark.parametrize("run", ["{reference_point: 100000000000000000000000}", "{reference_point: 6}",
                                 "{faults: {occlusions: [[6, 0.0, 1.0]]}}",
                                 "{faults: {occlusions: [[100000000000000000000000, 0.0, 1.0]]}}"])
def test_a_point_index_past_the_tasks_points_names_the_file_and_the_field(tmp_path, run):
    path = _task_file(tmp_path, ROWS + f"run: {run}\n")
    field = "reference_point" if "reference" in run else "occlusions"
    with pytest.raises(BadInput, match=rf"task file {path}: run\..*{field}"):
        load_run_file(path)


def test_the_cli_prefixes_the_file_too(tmp_path, capsys):
    from drakevs.cli import main
    path = _task_file(tmp_path, ROWS + "run: {reference_point: 100000000000000000000000}\n")
    assert main(["run", "--task", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"task file {path}: run.reference_point" in err[0]


# --- The hint of a number written as text says what to write.

@pytest.mark.parametrize("value, hint", [("1e3", "1.0e+3"), ("-2E-4", "1.0e+3"), ('"0.2"', "quotes"),
                                         ("'3'", "quotes"), ("inf", ".inf"), ('"-inf"', ".inf"), ("nan", ".nan")])
def test_a_number_written_as_text_gets_the_right_hint(tmp_path, value, hint):
    path = _task_file(tmp_path, ROWS + f"run: {{gain: {value}}}\n")
    with pytest.raises(BadInput, match=r"run\.gain must be a number") as info:
        load_run_file(path)
    assert hint in str(info.value)
