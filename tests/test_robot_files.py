"""Robot description files (`--robot FILE.yaml`): every field checked when the file is read, before any work, with
one line naming the file and the field (probe 3, C1-C10)."""
import pytest

from drakevs.errors import BadInput
from drakevs.robots.arms import UR5E_DESCRIPTION, get_arm

UR5E_URDF = UR5E_DESCRIPTION.parent / "ur5e.urdf"
GOOD = {"model": f"{UR5E_URDF}", "base_frame": "base_link", "camera_parent": "tool0",
        "camera_offset": "[0.0, 0.0, 0.05, 0.0, 0.0, 0.0]", "desired_camera": "[0.45, -0.2, 0.4, -1.5708, 0.0, -1.1]",
        "scale": "0.2", "home": "[0.0, -1.57, 1.57, -1.57, -1.57, 0.0]", "name": "my_ur5e"}

POSE_ROW_BAD = ['"abcdef"', '"0.2"', "0.2", "null", "[0, 0, 0]", "[0, 0, 0, 0, 0, 0, 0]", "[[0, 0, 0, 0, 0, 0]]",
                "[0, 0, .nan, 0, 0, 0]", "[0, 0, .inf, 0, 0, 0]", "[0, 0, 1.0e+9, 0, 0, 0]",
                "[0, 0, 0, 1.0e+300, 0, 0]", '[0, 0, "0.1", 0, 0, 0]', "[0, 0, true, 0, 0, 0]", "{a: 1}"]
BAD_VALUES = {
    "model": ["5", "true", "[a]", "{a: 1}", "null", '""', '"   "'],
    "camera_parent": ["5", "true", "[tool0]", "{a: 1}", "null"],
    "base_frame": ["5", "true", "[a]", "{a: 1}", "null"],
    "name": ["5", "true", "[a]", "{a: 1}", "null", '"   "', '"a\\nb"', '"a\\u0000b"', '"a\\u2028b"', '"."'],
    "camera_offset": POSE_ROW_BAD,
    "desired_camera": [v for v in POSE_ROW_BAD if v != "null"],  # null: no placement of its own (the default)
    "scale": ['"0.2"', '"abc"', "true", "[0.2]", "{a: 1}", "null", ".nan", ".inf", "-.inf", "0", "-0.2", "1.0e+9",
              "1.0e-300"],
    "home": ['"abcdef"', "0.5", "[[0, 1, 2, 3, 4, 5]]", "[0, 0, 0]", "[0, 0, 0, 0, 0, 0, 0]",
             "[0, 0, .nan, 0, 0, 0]", "[0, 0, .inf, 0, 0, 0]", '[0, 0, "0.1", 0, 0, 0]', "[0, 0, 1.0e+300, 0, 0, 0]",
             "[0, 0, 100, 0, 0, 0]", "{a: 1}"],
}
CASES = [(name, value) for name, values in BAD_VALUES.items() for value in values]


def _write(tmp_path, fields: dict, extra: str = "", file_name: str = "arm.yaml"):
    path = tmp_path / file_name
    path.write_text("".join(f"{k}: {v}\n" for k, v in fields.items()) + extra)
    return path


def _refused(path, *words):
    with pytest.raises(BadInput) as info:
        get_arm(str(path))
    message = str(info.value)
    assert "\n" not in message and str(path) in message, message
    for word in words:
        assert word in message, message
    return message


def test_the_good_file_loads(tmp_path):
    arm = get_arm(str(_write(tmp_path, GOOD)))
    assert arm.model.name == "my_ur5e" and arm.scale == 0.2


@pytest.mark.parametrize("name, value", CASES, ids=[f"{n}={v}" for n, v in CASES])
def test_a_bad_value_of_any_field_is_refused_naming_the_file_and_the_field(tmp_path, name, value):
    _refused(_write(tmp_path, {**GOOD, name: value}), name)


@pytest.mark.parametrize("name", ["model"])
def test_a_missing_required_field_is_refused(tmp_path, name):
    _refused(_write(tmp_path, {k: v for k, v in GOOD.items() if k != name}), name)


@pytest.mark.parametrize("name", list(GOOD))
def test_a_duplicate_key_is_refused_as_in_task_files(tmp_path, name):
    _refused(_write(tmp_path, GOOD, extra=f"{name}: {GOOD[name]}\n"), "duplicate key", name)


@pytest.mark.parametrize("text", ["[1, 2]", "5", '"abc"', "", "scale: [\n"])
def test_a_file_that_is_not_a_mapping_of_fields_is_refused(tmp_path, text):
    path = tmp_path / "arm.yaml"
    path.write_text(text)
    _refused(path)


def test_an_unknown_field_is_refused(tmp_path):
    _refused(_write(tmp_path, {**GOOD, "scael": "0.2"}), "scael")


def test_merge_keys_and_private_templates_are_read(tmp_path):
    text = ("_rows: &rows\n  camera_offset: [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]\n  scale: 0.3\n"
            f"<<: *rows\nmodel: {UR5E_URDF}\nbase_frame: base_link\ncamera_parent: tool0\nscale: 0.25\n")
    path = tmp_path / "arm.yaml"
    path.write_text(text)
    assert get_arm(str(path)).scale == 0.25  # the mapping's own key overrides the merged one


def test_a_home_outside_the_limits_names_the_joint_and_no_numpy_reprs(tmp_path):
    message = _refused(_write(tmp_path, {**GOOD, "home": "[0, 0, 100, 0, 0, 0]"}), "home[2]")
    assert "np.float64" not in message


@pytest.mark.parametrize("name, value", [("scale", '"0.2"'), ("camera_offset", '"abcdef"'), ("home", "[[0]]"),
                                         ("name", "5"), ("camera_parent", "5"), ("model", "5"),
                                         ("desired_camera", "[0, 0, 0, 1.0e+300, 0, 0]")])
def test_the_cli_refuses_a_bad_robot_file_with_exit_2_one_line_and_no_output(tmp_path, capsys, name, value):
    from drakevs.cli import main
    path = _write(tmp_path, {**GOOD, name: value})
    out = tmp_path / "out"
    assert main(["run", "--task", "seed1", "--robot", str(path), "--duration", "0.1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0] and str(path) in err[0] and "internal error" not in err[0]
    assert not out.exists()


def test_an_unreachable_goal_names_the_robot_file_and_its_fields(tmp_path, capsys):
    from drakevs.cli import main
    path = _write(tmp_path, {**GOOD, "desired_camera": "[50.0, 0.0, 0.4, -1.5708, 0.0, -1.1]"})
    assert main(["run", "--task", "seed1", "--robot", str(path), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "desired_camera" in err[0] and "unreachable" in err[0]


@pytest.mark.parametrize("name, value", [("scale", '"0.2"'), ("camera_offset", "[0, 0, 1.0e+9, 0, 0, 0]"),
                                         ("home", "[0, 0, 0]"), ("desired_camera", "[0, 0, 0, 1.0e+300, 0, 0]")])
def test_a_task_files_robot_section_gets_the_same_checks(tmp_path, name, value):
    from drakevs.scenarios.files import load_run_file
    section = "".join(f"  {k}: {v}\n" for k, v in {**GOOD, name: value}.items())
    path = tmp_path / "task.yaml"
    path.write_text("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
                    "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\nrobot:\n" + section)
    with pytest.raises(BadInput, match=rf"task file .*: robot[.:] ?.*{name}"):
        load_run_file(path)


@pytest.mark.parametrize("relative_model", ["arm.urdf", "./arm.urdf", "models/../arm.urdf"])
def test_equal_descriptions_in_two_folders_are_the_arms_of_their_own_model_files(tmp_path, relative_model):
    """Descriptions compare equal without their file: two files of the same fields naming the same relative model
    in two folders once gave the first folder's arm (and model file) for both."""
    import shutil
    arms = []
    for folder in ("a", "b"):
        (tmp_path / folder / "models").mkdir(parents=True)
        shutil.copy(UR5E_URDF, tmp_path / folder / "arm.urdf")
        arms.append(get_arm(str(_write(tmp_path / folder, {**GOOD, "model": relative_model}))))
    files = [arm.model.model_file for arm in arms]
    assert [str(f) for f in files] == [str((tmp_path / folder / "arm.urdf").resolve()) for folder in ("a", "b")]
