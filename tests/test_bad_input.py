"""Bad input (issue 8): every malformed task file or option ends with exit status 2, one stderr line naming the
problem, no traceback, and no result left behind as if the run were complete."""
import pytest

from drakevs.cli import EXIT_BAD_INPUT, main

INITIAL = "initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
DESIRED = "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n"
MINIMAL = INITIAL + DESIRED

# (name, YAML text, a word the one-line message must contain)
BAD_FILES = [
    ("missing_initial", DESIRED, "initial_camera"),
    ("missing_desired", INITIAL, "desired_camera"),
    ("extra_field", MINIMAL + "colour: red\n", "colour"),
    ("extra_nested_field", MINIMAL + "intrinsics: {fx: 1000.0, skew: 0.0}\n", "skew"),
    ("mistyped_number", MINIMAL.replace("-1.7", "abc"), "initial_camera"),
    ("mistyped_list", "initial_camera: 3.0\n" + DESIRED, "initial_camera"),
    ("short_pose_row", "initial_camera: [0.0, -1.7, 0.0]\n" + DESIRED, "initial_camera"),
    ("nan_value", MINIMAL.replace("-1.7", ".nan"), "finite"),
    ("infinite_value", MINIMAL.replace("-1.5", ".inf"), "finite"),
    ("nan_object_point", MINIMAL + "object_points: [[0, 0, .nan], [0.25, 0.25, 0], [-0.25, 0.25, 0], "
                                   "[-0.25, -0.25, 0]]\n", "finite"),
    ("behind_camera_at_start", "initial_camera: [0.0, 1.7, 0.0, 0.0, 0.0, -1.57]\n" + DESIRED, "behind"),
    ("three_points", MINIMAL + "object_points: [[0, 0, 0], [0.25, 0.25, 0], [-0.25, 0.25, 0]]\n", "at least 4"),
    ("coincident_points", MINIMAL + "object_points: [[0, 0, 0], [0, 0, 0], [-0.25, 0.25, 0], "
                                    "[-0.25, -0.25, 0]]\n", "coincide"),
    ("zero_focal", MINIMAL + "intrinsics: {fx: 0.0}\n", "fx"),
    ("negative_focal", MINIMAL + "intrinsics: {fy: -1000.0}\n", "fy"),
    ("zero_width", MINIMAL + "intrinsics: {width: 0}\n", "width"),
    ("negative_height", MINIMAL + "intrinsics: {height: -480}\n", "height"),
    ("point_outside_image", "initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.0]\n" + DESIRED, "outside the image"),
    ("unknown_method", MINIMAL + "run: {method: magic}\n", "magic"),
    ("zero_gain", MINIMAL + "run: {gain: 0.0}\n", "gain"),
    ("negative_gain", MINIMAL + "run: {gain: -0.5}\n", "gain"),
    ("zero_duration", MINIMAL + "run: {duration: 0.0}\n", "duration"),
    ("negative_period", MINIMAL + "run: {period: -0.02}\n", "period"),
    ("bad_weight", MINIMAL + "run: {weights: {sigma_d: -1.0}}\n", "sigma_d"),
    ("bad_depth_scale", MINIMAL + "run: {estimation: {depth_scale: 0.0}}\n", "depth_scale"),
    ("bad_noise", MINIMAL + "run: {faults: {pixel_noise_px: -1.0}}\n", "pixel_noise_px"),
    ("bad_occlusion", MINIMAL + "run: {faults: {occlusions: [[0, 3.0, 1.0]]}}\n", "occlusion"),
    ("not_a_mapping", "- 1\n- 2\n", "mapping"),
    ("not_yaml", "initial_camera: [0.0, -1.7\n", "YAML"),
    ("zero_scale", MINIMAL + "scale: 0.0\n", "scale"),
]
UNREACHABLE = "initial_camera: [0.0, -60.0, 0.0, 0.0, 0.0, -1.57]\n" + DESIRED  # 12 m away on the 0.2 scene

# (name, extra CLI arguments, a word the message must contain)
BAD_ARGS = [
    ("unknown_method", ["--method", "magic"], "magic"),
    ("zero_gain", ["--gain", "0"], "gain"),
    ("negative_duration", ["--duration", "-1"], "duration"),
    ("nan_gain", ["--gain", "nan"], "gain"),
    ("mistyped_gain", ["--gain", "fast"], "gain"),
    ("unknown_robot", ["--robot", "ur5"], "ur5"),
    ("unknown_task", ["--task", "seed3"], "seed3"),
    ("missing_file", ["--task", "/nonexistent/task.yaml"], "no such file"),
    ("negative_noise", ["--pixel-noise", "-1"], "pixel_noise"),
    ("negative_latency", ["--latency", "-2"], "latency"),
    ("bad_occlusion_syntax", ["--occlude", "2:3"], "K:T0:T1"),
    ("occlusion_of_missing_point", ["--occlude", "9:1:2"], "point 9"),
    ("short_hand_eye", ["--hand-eye", "0.01,0,0"], "pose row"),
    ("zero_focal_scale", ["--focal-scale", "0"], "focal_scale"),
    ("unknown_option", ["--colour", "red"], "colour"),
]


def _check_failure(capsys, out, argv, word):
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == EXIT_BAD_INPUT, captured.err
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("drakevs: error: ") and "Traceback" not in captured.err
    assert word.lower() in lines[0].lower(), lines[0]
    assert not (out / "result.json").exists() and not (out / "log.csv").exists()


@pytest.mark.parametrize("name,text,word", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_malformed_task_file_fails_in_one_line(tmp_path, capsys, name, text, word):
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    _check_failure(capsys, out, ["run", "--task", str(path), "--out", str(out), "--duration", "0.1"], word)


@pytest.mark.parametrize("name,args,word", BAD_ARGS, ids=[c[0] for c in BAD_ARGS])
def test_bad_option_fails_in_one_line(tmp_path, capsys, name, args, word):
    out = tmp_path / "out"
    _check_failure(capsys, out, ["run", "--out", str(out), "--duration", "0.1"] + args, word)


def test_initial_pose_the_iiwa_cannot_reach_fails_in_one_line(tmp_path, capsys):
    path = tmp_path / "far.yaml"
    path.write_text(UNREACHABLE)
    out = tmp_path / "out"
    _check_failure(capsys, out, ["run", "--task", str(path), "--robot", "iiwa", "--out", str(out),
                                 "--duration", "0.1"], "unreachable")


def test_the_corpus_is_large_enough_and_a_good_file_runs(tmp_path, capsys):
    assert len(BAD_FILES) + len(BAD_ARGS) >= 30
    path = tmp_path / "good.yaml"
    path.write_text(MINIMAL)
    out = tmp_path / "out"
    assert main(["run", "--task", str(path), "--out", str(out), "--duration", "0.1"]) == 0
    assert (out / "result.json").exists() and (out / "log.csv").exists()


# --- BadInput messages are one line, whatever value they echo (I8): numpy arrays of any shape, multi-line text

def _api_calls_with(value):
    """Calls of the Python API, each handed `value` where an array or a number goes."""
    from pydrake.systems.framework import DiagramBuilder

    import drakevs
    from drakevs.config import RunConfig
    from drakevs.errors import check_array, check_integer, check_real
    return {
        "add_visual_servo joint_limits": lambda: drakevs.add_visual_servo(DiagramBuilder(), "seed2",
                                                                          joint_limits=value),
        "add_visual_servo joint_velocity_limits": lambda: drakevs.add_visual_servo(
            DiagramBuilder(), "seed2", joint_limits=[[-1.0] * 7, [1.0] * 7], joint_velocity_limits=value),
        "RunConfig gain": lambda: RunConfig(gain=value),
        "RunConfig method": lambda: RunConfig(method=value),
        "check_real": lambda: check_real("x", value),
        "check_integer": lambda: check_integer("x", value),
        "check_array shape": lambda: check_array("x", value, shape=(1,)),
    }


def _bad_values():
    import numpy as np
    rng = np.random.default_rng(8)
    values = [np.array([[-1.0, 1.0]] * 7), np.full((3, 4, 2), np.nan), -np.ones((7, 1)), np.eye(6) * -1e9,
              "line one\nline two\r\n   indented", np.array(["a\nb", "c"])]
    for _ in range(6):  # arrays of random shapes and magnitudes
        shape = tuple(rng.integers(1, 6, size=rng.integers(1, 4)))
        values.append(rng.normal(size=shape) * 10.0 ** rng.integers(-8, 9) - 5.0)
    return values


@pytest.mark.parametrize("value", _bad_values(), ids=lambda v: f"{type(v).__name__}{getattr(v, 'shape', '')}")
def test_bad_input_messages_of_array_valued_arguments_are_one_line(value):
    from drakevs.errors import BadInput
    raised = 0
    for name, call in _api_calls_with(value).items():
        try:
            call()
        except BadInput as err:
            raised += 1
            message = str(err)
            assert message and len(message.splitlines()) == 1 and "\n" not in message, (name, message)
            assert message == message.strip() and "  \n" not in message
    assert raised >= 3  # the value is bad for most of them


def test_bad_input_itself_keeps_one_line():
    from drakevs.errors import BadInput, shown
    assert str(BadInput("a\n   b\r\nc")) == "a b c"
    assert "\n" not in shown(__import__("numpy").eye(4))
